"""`formation fly` end to end on the lockstep bundled SITL: Table-4 bounds, metrics.json, plots, .tlog contents."""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import math
from pathlib import Path

import pytest
from companion_helpers import OFFBOARD_MAIN_MODE, mode_requests, read_tlog, received, sent, short_paper_mission

from autopilot.cli import main
from link import COMPANION

pytestmark = pytest.mark.timeout(120)

VEHICLES = ("leader", "f1", "f2", "ugv")
QUADS = ("leader", "f1", "f2")
SIMULATE_KEYS = {"abs_error_at", "rms_error_m", "max_xy_error_after_disturbance_m", "settling_time_s",
                 "thrust_total_variation_per_s", "tilt_cmd_total_variation_per_s"}
TABLE4_ANSTS = {"leader": (0.005, 0.01), "f1": (0.01, 0.02), "f2": (0.01, 0.02)}  # |e_X|, |e_Y| [m]


@pytest.fixture(scope="module")
def clean_flight(tmp_path_factory) -> tuple[Path, str]:
    """A 12 s paper-spiral flight (disturbance from 6 s), ANSTS tuned at 100 Hz; its output folder and stdout."""
    work = tmp_path_factory.mktemp("fly")
    out = work / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(["fly", str(short_paper_mission(work)), "--gains", "tuned", "--lockstep", "--out", str(out)])
    assert status == 0, printed.getvalue()
    return out, printed.getvalue()


def test_a_short_flight_meets_table_4_at_the_report_time(clean_flight) -> None:
    out, printed = clean_flight
    assert "e_X leader @ 10.0 s" in printed and "completed" in printed
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["mode"] == "fly" and doc["outcome"] == "completed" and doc["delay_compensation"] is True
    result = doc["results"]["ansts"]
    assert set(result["vehicles"]) == set(VEHICLES) and "rms_offset_error_m" in result["formation"]
    for name, (bound_x, bound_y) in TABLE4_ANSTS.items():
        vehicle = result["vehicles"][name]
        assert set(vehicle) >= SIMULATE_KEYS
        error = vehicle["abs_error_at"]["10.0"]
        assert error["x"] <= bound_x and error["y"] <= bound_y, (name, error)
        assert vehicle["max_xy_error_after_disturbance_m"] < 0.02
    for name in ("xy_paths", "tracking_ansts", "errors", "adaptive_estimates", "attitude_cmd", "formation"):
        assert (out / f"{name}.png").stat().st_size > 10_000


def test_every_tlog_replays_with_the_setpoints_sent_and_the_telemetry_received(clean_flight) -> None:
    out, _ = clean_flight
    doc = json.loads((out / "metrics.json").read_text())
    for name in VEHICLES:
        messages = read_tlog(out / f"{name}.tlog")
        times = [m._timestamp for m in messages]
        assert times == sorted(times) and times[0] > 1.7e9  # companion clock (lockstep epoch), in order
        assert len(received(messages, "HEARTBEAT")) > 10 and len(sent(messages, "HEARTBEAT")) > 10
        theirs = [m for m in messages if m.get_srcSystem() != COMPANION.system_id]
        assert len(theirs) >= doc["link"][name]["rx_messages"]
        assert len(received(messages, "LOCAL_POSITION_NED")) > 12 * 90  # requested at the loop rate, 100 Hz
        if name in QUADS:
            setpoints = sent(messages, "SET_ATTITUDE_TARGET")
            assert len(setpoints) > 12 * 100 and all(0.0 <= m.thrust <= 1.0 for m in setpoints)
            assert all(math.isclose(sum(c * c for c in m.q), 1.0, rel_tol=1e-5) for m in setpoints)
        else:
            setpoints = sent(messages, "SET_POSITION_TARGET_LOCAL_NED")
            assert len(setpoints) > 12 * 100 and all(m.coordinate_frame == 8 for m in setpoints)  # BODY_NED


def test_offboard_is_requested_only_after_a_second_of_setpoints(clean_flight) -> None:
    out, _ = clean_flight
    for name in VEHICLES:
        messages = read_tlog(out / f"{name}.tlog")
        kind = "SET_ATTITUDE_TARGET" if name in QUADS else "SET_POSITION_TARGET_LOCAL_NED"
        offboard = mode_requests(messages, OFFBOARD_MAIN_MODE)[0]._timestamp
        before = [m._timestamp for m in sent(messages, kind) if m._timestamp <= offboard]
        assert offboard - before[0] >= 1.0
        assert max(b - a for a, b in itertools.pairwise(before)) < 0.5  # streaming (PX4: >= 2 Hz), no gap


def test_with_link_latency_and_loss_the_mission_completes_within_5_cm(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    args = ["fly", str(short_paper_mission(tmp_path)), "--gains", "tuned", "--lockstep", "--link-latency-ms", "20",
            "--link-loss", "0.05", "--no-plots", "--out", str(out)]
    assert main(args) == 0, capsys.readouterr().out
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["delay_ms"] == 20.0 and doc["link_loss"] == 0.05
    for name in QUADS:
        assert doc["results"]["ansts"]["vehicles"][name]["max_xy_error_after_disturbance_m"] <= 0.05
        assert doc["link"][name]["telemetry_age_ms"] == pytest.approx(20.0, abs=2.0)
        assert doc["link"][name]["loss_ratio"] == pytest.approx(0.05, abs=0.02)
