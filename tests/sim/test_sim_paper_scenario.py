"""The paper scenario in-process: Table 4 bounds, the ANSTS-vs-AST claim, tuned gains, the UGV.

Bounds come from the paper's Table 4 (ANSTS column) and the acceptance items of the control-core
issue; the simulated figures are in the assertion messages.
"""

from pathlib import Path

import numpy as np
import pytest

from autopilot.inprocess import simulate
from autopilot.metrics import controller_metrics
from autopilot.mission import load_mission
from autopilot.simulate import traces_from_result

MISSION = load_mission(Path(__file__).resolve().parents[2] / "missions" / "paper-spiral.toml")
QUADS = ("leader", "f1", "f2")
TABLE4_ANSTS = {"leader": (0.005, 0.01), "f1": (0.01, 0.02), "f2": (0.01, 0.02)}


def metrics(controller, gains, rate=1000.0, delay_ms=0.0):
    res = simulate(MISSION, controller=controller, gains=gains, rate_hz=rate, delay_ms=delay_ms)
    assert np.all(np.isfinite(res.log)), f"{controller}/{gains}: NaN or inf in the log"
    traces = traces_from_result(res)
    return controller_metrics(traces, (45.0,), MISSION.disturbance.onset_s, 0.02, MISSION.duration_s)["vehicles"]


@pytest.fixture(scope="module")
def paper():
    return {c: metrics(c, "paper") for c in ("ansts", "ast")}


@pytest.fixture(scope="module")
def tuned_1khz():
    return {c: metrics(c, "tuned") for c in ("ansts", "pid")}


def test_paper_gains_ansts_meet_table4_at_45s(paper):
    for name in QUADS:
        e = paper["ansts"][name]["abs_error_at"]["45.0"]
        bx, by = TABLE4_ANSTS[name]
        assert e["x"] <= bx and e["y"] <= by, f"{name}: |e| at 45 s = ({e['x']:.4f}, {e['y']:.4f}) m"


def test_paper_claim_ansts_beats_ast_after_the_disturbance(paper):
    for name in QUADS:
        ansts = paper["ansts"][name]["max_xy_error_after_disturbance_m"]
        ast = paper["ast"][name]["max_xy_error_after_disturbance_m"]
        assert ansts < ast, f"{name}: ANSTS {ansts:.4f} m vs AST {ast:.4f} m"


def test_tuned_gains_at_1khz(tuned_1khz):
    for name in QUADS:
        v = tuned_1khz["ansts"][name]
        e = v["abs_error_at"]["45.0"]
        assert max(e["x"], e["y"]) <= 0.005, f"{name}: {e}"
        assert v["settling_time_s"] is not None and v["settling_time_s"] <= 1.0, f"{name}: {v['settling_time_s']}"
        pid = tuned_1khz["pid"][name]["max_xy_error_after_disturbance_m"]
        ansts = v["max_xy_error_after_disturbance_m"]
        assert ansts < pid, f"{name}: {ansts} vs PID {pid}"


def test_tuned_gains_at_100hz_track_and_do_not_chatter():
    v = metrics("ansts", "tuned", rate=100.0)
    e = v["leader"]["abs_error_at"]["45.0"]
    assert max(e["x"], e["y"]) <= 0.01, e
    for name in QUADS:
        assert v[name]["thrust_total_variation_per_s"] <= 300.0
        assert v[name]["tilt_cmd_total_variation_per_s"] <= 15.0
    for name in ("f1", "f2"):
        assert v[name]["max_xy_error_after_disturbance_m"] <= 0.05, v[name]


def test_tuned_gains_survive_20ms_of_link_delay_at_100hz():
    v = metrics("ansts", "tuned", rate=100.0, delay_ms=20.0)
    for name in QUADS:  # bounded (the companion issue compensates the delay); diverging would be metres
        assert v[name]["max_xy_error_after_disturbance_m"] < 0.3, v[name]


def test_ugv_holds_its_slot_with_a_bounded_steady_error(paper):
    ugv = paper["ansts"]["ugv"]
    assert ugv["max_xy_error_after_disturbance_m"] < 0.2
    assert ugv["rms_error_m"]["x"] < 0.1 and ugv["rms_error_m"]["y"] < 0.1


def test_simulation_is_deterministic():
    a = simulate(MISSION, controller="ansts", gains="paper", rate_hz=100.0)
    b = simulate(MISSION, controller="ansts", gains="paper", rate_hz=100.0)
    np.testing.assert_array_equal(a.log, b.log)


def test_delay_compensation_recovers_most_of_the_20ms_delay_cost():
    res = simulate(MISSION, controller="ansts", gains="tuned", rate_hz=100.0, delay_ms=20.0, predict_horizon_s=0.02)
    v = controller_metrics(traces_from_result(res), (45.0,), MISSION.disturbance.onset_s, 0.02,
                           MISSION.duration_s)["vehicles"]
    for name in QUADS:  # uncompensated: 12-13 cm
        assert v[name]["max_xy_error_after_disturbance_m"] <= 0.05, v[name]
    assert v["ugv"]["max_xy_error_after_disturbance_m"] <= 0.2, v["ugv"]
