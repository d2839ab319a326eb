"""`formation mission plan` exports: .plan (PX4 / ArduPilot), WPL 110 and GeoJSON, and reading them back."""

from __future__ import annotations

import asyncio
import json
import shutil
import socket
import sys
from pathlib import Path

import numpy as np
import pytest
from inspection_helpers import MISSIONS, write_mission
from pymavlink import mavwp

from autopilot.cli import main
from autopilot.inspection.export import vehicle_waypoints
from autopilot.inspection.waypoints import read_mission_file
from autopilot.mission import load_mission

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")
MISSION = MISSIONS / "solar-small.toml"
VEHICLES = {"lead": "quad", "left": "quad", "right": "quad", "ugv": "rover"}
LATLON_TOL_DEG = 1e-7
ALT_TOL_M = 1e-3
WPL_LATLON_TOL_DEG = 5e-7  # pymavlink's mavwp.save prints %f: 6 decimals, half a unit of the last one
TAKEOFF, WAYPOINT, RTL, LAND, CHANGE_SPEED = 22, 16, 20, 21, 178
FRAME_MISSION, FRAME_RELATIVE = 2, 3


def _plan(tmp_path_factory, *flags: str) -> Path:
    out = tmp_path_factory.mktemp("exports")
    assert main(["mission", "plan", str(MISSION), "--out", str(out), *flags]) == 0
    return out


@pytest.fixture(scope="module")
def px4_rtl(tmp_path_factory) -> Path:
    return _plan(tmp_path_factory)  # the defaults: --firmware px4 --end rtl


@pytest.fixture(scope="module")
def ardupilot_land(tmp_path_factory) -> Path:
    return _plan(tmp_path_factory, "--firmware", "ardupilot", "--end", "land")


@pytest.fixture(scope="module")
def planned() -> dict[str, np.ndarray]:
    """Every vehicle's planned waypoints: (n, 3) lat, lon, altitude AMSL."""
    mission = load_mission(MISSION)
    frame = mission.inspection_plan.frame
    return {name: frame.to_geodetic(vehicle_waypoints(mission, name)[0]) for name in VEHICLES}


def _commands(quad: bool, n: int, end: str) -> list[int]:
    last = {"rtl": [RTL], "land": [LAND] if quad else []}[end]
    return [TAKEOFF] * quad + [CHANGE_SPEED] + [WAYPOINT] * n + last


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("case, firmware_type, end", [("px4_rtl", 12, "rtl"), ("ardupilot_land", 3, "land")])
def test_plan_validity(request, case: str, firmware_type: int, end: str, vehicle: str, planned):
    doc = json.loads((request.getfixturevalue(case) / f"{vehicle}.plan").read_text())
    assert {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"} <= set(doc)
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    mission = doc["mission"]
    quad = VEHICLES[vehicle] == "quad"
    assert mission["version"] == 2 and mission["firmwareType"] == firmware_type
    assert mission["vehicleType"] == (2 if quad else 10) and mission["globalPlanAltitudeMode"] == 1
    assert mission["cruiseSpeed"] > 0 and mission["hoverSpeed"] > 0
    home_lat, home_lon, home_alt = mission["plannedHomePosition"]
    items = mission["items"]
    assert [i["command"] for i in items] == _commands(quad, len(planned[vehicle]), end)
    for k, item in enumerate(items):
        assert item["type"] == "SimpleItem" and item["autoContinue"] is True and item["doJumpId"] == k + 1
        assert len(item["params"]) == 7 and all(isinstance(p, float) for p in item["params"])
        assert item["frame"] == (FRAME_MISSION if item["command"] in (RTL, CHANGE_SPEED) else FRAME_RELATIVE)
        if item["frame"] == FRAME_RELATIVE:  # QGC's altitude fields
            assert item["Altitude"] == item["params"][6] and item["AltitudeMode"] == 1
            assert item["AMSLAltAboveTerrain"] is None
    waypoints = [i for i in items if i["command"] == WAYPOINT]
    first_alt = planned[vehicle][0, 2] - home_alt
    if quad:  # straight up over home to the first waypoint's height
        assert items[0]["params"][4:] == pytest.approx([home_lat, home_lon, first_alt], abs=1e-9)
    assert items[0 + quad]["params"][:3] == [1.0, mission["cruiseSpeed"], -1.0]  # ground speed, no throttle change
    yaw = [w["params"][3] for w in waypoints]
    assert all(y == 0.0 for y in yaw) if firmware_type == 3 else any(y != 0.0 for y in yaw)
    if end == "land" and quad:
        assert items[-1]["params"][4:] == pytest.approx([*waypoints[-1]["params"][4:6], 0.0], abs=1e-9)
    if end == "land" and not quad:  # a rover stops and holds at its last waypoint
        assert items[-1]["command"] == WAYPOINT
    assert doc["geoFence"]["polygons"][0]["inclusion"] is True and doc["rallyPoints"]["points"] == []


@pytest.mark.parametrize("case, end", [("px4_rtl", "rtl"), ("ardupilot_land", "land")])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_plan_and_wpl_round_trip(request, case: str, end: str, vehicle: str, planned):
    """Export -> our import: the same commands, the planned waypoints (WPL: to mavwp's 6 decimals)."""
    out = request.getfixturevalue(case)
    plan = read_mission_file(out / f"{vehicle}.plan", "key")
    wpl = read_mission_file(out / f"{vehicle}.waypoints", "key")
    expected = _commands(VEHICLES[vehicle] == "quad", len(planned[vehicle]), end)
    assert [i.command for i in plan.items] == [i.command for i in wpl.items] == expected
    assert [i.frame for i in plan.items] == [i.frame for i in wpl.items]
    p, w, ref = np.array(plan.points), np.array(wpl.points), planned[vehicle]
    np.testing.assert_allclose(p[:, :2], ref[:, :2], rtol=0, atol=LATLON_TOL_DEG)
    np.testing.assert_allclose(p[:, 2], ref[:, 2], rtol=0, atol=ALT_TOL_M)
    np.testing.assert_allclose(w[:, :2], ref[:, :2], rtol=0, atol=WPL_LATLON_TOL_DEG)
    np.testing.assert_allclose(w[:, :2], np.round(ref[:, :2], 6), rtol=0, atol=1e-9)
    np.testing.assert_allclose(w[:, 2], ref[:, 2], rtol=0, atol=ALT_TOL_M)
    assert plan.home_amsl_m == pytest.approx(wpl.home_amsl_m, abs=ALT_TOL_M)
    for a, b in zip(plan.items, wpl.items, strict=True):
        np.testing.assert_allclose(a.params[:4], b.params[:4], rtol=0, atol=1e-6)


@pytest.mark.parametrize("case", ["px4_rtl", "ardupilot_land"])
def test_wpl_loads_in_pymavlink(request, case: str):
    """pymavlink's own loader (what MAVProxy's `wp load` calls): home as item 0, then the .plan's items."""
    out = request.getfixturevalue(case)
    for vehicle in VEHICLES:
        doc = json.loads((out / f"{vehicle}.plan").read_text())["mission"]
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(out / f"{vehicle}.waypoints")) == len(doc["items"]) + 1
        home = loader.wp(0)
        assert (home.seq, home.current, home.frame, home.command) == (0, 1, 0, WAYPOINT)
        assert [home.x, home.y, home.z] == pytest.approx(doc["plannedHomePosition"], abs=1e-6)
        for k, item in enumerate(doc["items"], start=1):
            w = loader.wp(k)
            assert (w.seq, w.current, w.frame, w.command, w.autocontinue) == (k, 0, item["frame"], item["command"], 1)
            assert [w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z] == pytest.approx(item["params"], abs=1e-6)


def test_geojson_waypoints_round_trip(px4_rtl: Path, planned):
    geo = read_mission_file(px4_rtl / "plan.geojson", "key")
    assert [i.command for i in geo.items] == [WAYPOINT] * len(planned["lead"])
    np.testing.assert_allclose(np.array(geo.points)[:, :2], planned["lead"][:, :2], rtol=0, atol=LATLON_TOL_DEG)
    np.testing.assert_allclose(np.array(geo.points)[:, 2], planned["lead"][:, 2], rtol=0, atol=ALT_TOL_M)


@pytest.mark.parametrize("name, tol_m", [("lead.plan", 1e-6), ("lead.waypoints", 0.07), ("plan.geojson", 1e-6)])
def test_leader_path_file_reads_all_three(px4_rtl: Path, tmp_path: Path, name: str, tol_m: float):
    """Each export of the leader, as inspection.leader_path_file, plans the original path."""
    original = load_mission(MISSION).inspection_plan.paths["lead"]
    (tmp_path / name).write_bytes((px4_rtl / name).read_bytes())
    text = MISSION.read_text().replace("[inspection]\n", f'[inspection]\nleader_path_file = "{name}"\n')
    imported = load_mission(write_mission(tmp_path, text)).inspection_plan.paths["lead"]
    np.testing.assert_allclose(imported.waypoints, original.waypoints, rtol=0, atol=tol_m)
    assert imported.duration == pytest.approx(original.duration, abs=0.05)


def test_bad_firmware_is_one_line(capsys, tmp_path: Path):
    with pytest.raises(SystemExit) as exc:
        main(["mission", "plan", str(MISSION), "--out", str(tmp_path), "--firmware", "inav"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert "argument --firmware: invalid choice: 'inav'" in err and "'px4'" in err and "'ardupilot'" in err, err
    assert not any(tmp_path.iterdir())  # nothing written


def _unused_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.asyncio
@pytest.mark.timeout(60)
@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed (pip install MAVProxy)")
@pytest.mark.parametrize("case", ["px4_rtl", "ardupilot_land"])
async def test_mavproxy_wp_load_offline(request, case: str, tmp_path: Path):
    """MAVProxy's `wp load` reads our WPL file without a vehicle (its upload is the SITL tests' business)."""
    wpl = request.getfixturevalue(case) / "lead.waypoints"
    count = len(wpl.read_text().splitlines()) - 1
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        MAVPROXY,
        f"--master=udpout:127.0.0.1:{_unused_udp_port()}",
        "--non-interactive",
        f"--state-basedir={tmp_path}",
        "--default-modules=wp",
        f"--cmd=wp load {wpl}; wp status",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.STDOUT,
        cwd=tmp_path,
    )
    assert proc.stdout is not None
    output = []
    try:
        async with asyncio.timeout(40):
            while not output or "waypoints" not in output[-1] or "Have" not in output[-1]:
                line = (await proc.stdout.readline()).decode()
                assert line, "MAVProxy exited:\n" + "".join(output)
                output.append(line)
    finally:
        proc.terminate()
        await proc.wait()
    text = "".join(output)
    assert f"Loaded {count} waypoints from {wpl}" in text and f"Have {count} of {count} waypoints" in text, text
