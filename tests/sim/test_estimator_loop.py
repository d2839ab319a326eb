"""`simulate` on the realistic profile flies on each quad's estimator: bounded true error with RTK, GNSS-size
true errors with GNSS and no lasting saturation, and metrics.json's true / estimated / estimator blocks."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from autopilot.control import loop as C
from autopilot.inprocess import simulate
from autopilot.mission import Mission, load_mission
from autopilot.run_report import run_metrics
from autopilot.simulate import traces_from_result
from sitl import kernel as K
from sitl.config import PositionSensor

MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral-realistic.toml"


def _mission(position: PositionSensor, duration: float) -> Mission:
    m = load_mission(MISSION)
    rc = m.plant.realistic
    sensors = dataclasses.replace(rc.sensors, position=position)
    plant = dataclasses.replace(m.plant, realistic=dataclasses.replace(rc, sensors=sensors))
    return dataclasses.replace(m, duration_s=duration, plant=plant)


def test_rtk_true_error_bounded_and_reported_beside_the_estimated_one():
    m = _mission("rtk", 45.0)
    res = simulate(m, controller="ansts", seed=2)
    assert res.estimated
    metrics = run_metrics(m, traces_from_result(res), m.duration_s)
    for name in ("leader", "f1", "f2"):
        v = metrics["vehicles"][name]
        assert v["max_xy_error_after_disturbance_m"] < 0.10  # true error
        assert v["estimated"]["max_xy_error_after_disturbance_m"] < 0.10
        assert v["estimator"]["max_xy_error_m"] < 0.05  # RTK: centimetres
        assert 0.002 < v["estimator"]["rms_error_m"]["x"] < 0.02
        assert v["estimator"]["rms_error_m"]["x"] != v["rms_error_m"]["x"]
    lg = res.log[:, 0]
    assert np.max(np.abs(lg[:, K.L_EST_POS:K.L_EST_POS + 3] - lg[:, K.L_POS:K.L_POS + 3])) > 1e-4  # not the truth
    assert np.all(lg[10:, K.L_EST_SIGMA:K.L_EST_SIGMA + 3] > 0.0)


def test_gnss_true_errors_are_metres_and_the_loops_do_not_saturate_for_good():
    m = _mission("gnss", 40.0)
    res = simulate(m, controller="ansts", seed=1)
    metrics = run_metrics(m, traces_from_result(res), m.duration_s)
    tilt_max = m.limits.tilt_max
    for i, name in enumerate(res.names):
        if res.kinds[i] != "quad":
            continue
        v = metrics["vehicles"][name]
        true_rms = np.hypot(v["rms_error_m"]["x"], v["rms_error_m"]["y"])
        est_rms = np.hypot(v["estimated"]["rms_error_m"]["x"], v["estimated"]["rms_error_m"]["y"])
        assert 0.2 < true_rms < 3.0, (name, true_rms)  # the size GNSS implies (0.3 m white + 0.7 m correlated)
        assert est_rms < 0.5 * true_rms, (name, est_rms, true_rms)  # the companion believes it tracks
        lg = res.log[:, i]
        saturated = ((np.abs(lg[:, K.L_SP + C.SP_ROLL]) > tilt_max - 0.01)
                     | (np.abs(lg[:, K.L_SP + C.SP_PITCH]) > tilt_max - 0.01) | (lg[:, K.L_SP + C.SP_THRUST] > 0.99))
        assert saturated.mean() < 0.1 and saturated[-500:].mean() < 0.5, (name, saturated.mean())
        exy = np.hypot(*(lg[:, K.L_POS:K.L_POS + 2] - lg[:, K.L_REF_POS:K.L_REF_POS + 2]).T)
        assert np.max(exy) < 5.0 and np.max(exy[-500:]) < 3.0  # not diverging
