"""`formation fly --lockstep --sitl-firmware ardupilot`: the companion's ArduPilot path on the ArduPilot personality.

The paper spiral, shortened (12 s, disturbance from 6 s, report at 10 s), against ArduCopter /
ArduRover-like vehicles: Table 4's bounds as with the PX4 personality, the modes in the .tlogs are
ArduPilot's (GUIDED_NOGPS flight, LAND; the rover GUIDED, HOLD), and the PX4 personality's run of
the same mission meets the same bounds.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from companion_helpers import read_tlog, short_paper_mission
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.cli import main

pytestmark = pytest.mark.timeout(240)

TABLE4_ANSTS = {"leader": (0.005, 0.01), "f1": (0.01, 0.02), "f2": (0.01, 0.02)}  # |e_X|, |e_Y| [m]


def _fly(work: Path, firmware: str) -> tuple[Path, str]:
    out = work / firmware
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(["fly", str(short_paper_mission(work)), "--gains", "tuned", "--lockstep", "--no-plots",
                       "--sitl-firmware", firmware, "--out", str(out)])
    assert status == 0, printed.getvalue()
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def flights(tmp_path_factory) -> dict[str, Path]:
    work = tmp_path_factory.mktemp("fly-ardupilot")
    return {firmware: _fly(work, firmware)[0] for firmware in ("ardupilot", "px4")}


def _results(out: Path) -> dict:
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["outcome"] == "completed"
    return doc["results"]["ansts"]["vehicles"]


def test_table_4_at_the_report_time_as_with_px4(flights) -> None:
    ardupilot, px4 = _results(flights["ardupilot"]), _results(flights["px4"])
    for name, (bound_x, bound_y) in TABLE4_ANSTS.items():
        for results in (ardupilot, px4):  # the same cells pass on both personalities
            error = results[name]["abs_error_at"]["10.0"]
            assert error["x"] <= bound_x and error["y"] <= bound_y, (name, error)
        # after the onset: within 2 cm, as the PX4 personality (the runs differ by a few mm: the ArduPilot path
        # reads GUID_OPTIONS first, which shifts its commands and telemetry grid by a tick or two)
        key = "max_xy_error_after_disturbance_m"
        worst, reference = ardupilot[name][key], px4[name][key]
        assert worst < 0.02 and reference < 0.02, (name, worst, reference)


def _heartbeats(tlog: Path) -> tuple[set[tuple[int, int]], list[str]]:
    kinds, modes = set(), []
    for msg in read_tlog(tlog):
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
            kinds.add((msg.autopilot, msg.type))
            name = mavutil.mode_string_v10(msg)
            if not modes or modes[-1] != name:
                modes.append(name)
    return kinds, modes


def test_the_vehicles_were_arducopter_and_ardurover(flights) -> None:
    kinds, modes = _heartbeats(flights["ardupilot"] / "leader.tlog")
    assert kinds == {(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR)}
    assert modes == ["STABILIZE", "GUIDED_NOGPS", "LAND"]
    kinds, modes = _heartbeats(flights["ardupilot"] / "ugv.tlog")
    assert kinds == {(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_GROUND_ROVER)}
    assert modes == ["MANUAL", "GUIDED", "HOLD"]
