"""MAVSDK ``mission_raw.import_qgroundcontrol_mission`` of a `.plan` that `formation mission plan` wrote.

A small solar-park inspection (the solar-small mission cut to two 12 m rows, so that its leader's
plan flies in about half a minute of real time), planned with `formation mission plan --end
land`; MAVSDK imports the leader's QGroundControl plan, uploads it raw, starts it; the SITL flies
TAKEOFF, DO_CHANGE_SPEED, the waypoints and LAND to completion and touches down on the LAND item.
"""

from __future__ import annotations

import asyncio
import json
import math
from dataclasses import replace
from pathlib import Path

import pymap3d
import pytest
from sitl_harness import LOOPBACK, free_port_block, wait_until

from autopilot.cli import main
from sitl.clock import RealTime
from sitl.modes import Mode
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(150)]

SOLAR = Path(__file__).resolve().parents[2] / "missions" / "solar-small.toml"


def tiny_inspection(tmp_path: Path) -> Path:
    """solar-small with 2 rows of 12 m, 5.5 m above the panels, the three quads only."""
    text = SOLAR.read_text()
    cuts = [("rows = 6", "rows = 2"), ("row_length_m = 60.0", "row_length_m = 12.0"),
            ("height_above_panels_m = 8.0", "height_above_panels_m = 5.5"), ('name = "solar-small"', 'name = "tiny"'),
            ("at_s = [30.0, 60.0]", "at_s = [10.0]"),
            ('[[inspection.trenches]]\nname = "south-east"\nned_m = [[-4.0, -4.0], [-4.0, 34.0], [20.0, 34.0]]\n', ""),
            ('[[vehicles]]\nname = "ugv"\ntype = "rover"\n', "")]
    for old, new in cuts:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


async def test_mavsdk_imports_a_formation_plan_uploads_and_flies_it_to_completion(tmp_path: Path) -> None:
    plans = tmp_path / "plans"
    assert main(["mission", "plan", str(tiny_inspection(tmp_path)), "--out", str(plans), "--end", "land"]) == 0
    plan_path = plans / "lead.plan"
    items = json.loads(plan_path.read_text())["mission"]["items"]
    assert [i["command"] for i in items][:2] == [22, 178] and items[-1]["command"] == 21  # TAKEOFF, speed ... LAND
    base = free_port_block(1)
    config = replace(SitlConfig(), clock=RealTime(1.0), ports=Ports(remote_base=base, local_base=0, bind_host=LOOPBACK))
    async with SitlServer([parse_vehicle_spec("quad:lead")], config) as server:
        vehicle = server.vehicles[0]
        fw = vehicle.firmware
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpin://{LOOPBACK}:{vehicle.remote[1]}")
            system = await sdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            mission_raw, action = MissionRawAsync(system), ActionAsync(system)
            imported = await mission_raw.import_qgroundcontrol_mission(str(plan_path))
            assert [m.command for m in imported.mission_items] == [i["command"] for i in items]
            async with asyncio.timeout(20):
                await mission_raw.upload_mission(imported.mission_items)
            assert [i.command for i in fw.mission.plans[0]] == [i["command"] for i in items]
            await action.arm()
            await mission_raw.start_mission()
            await wait_until(lambda: fw.mode is Mode.AUTO_MISSION, 5.0, "AUTO.MISSION")
            await wait_until(lambda: fw.mission_runner.finished and fw.landed, 70.0, "the plan flown and landed")
            async with asyncio.timeout(10):
                assert await mission_raw.is_mission_finished()
    land = items[-1]["params"]
    origin = server.config.origin
    north, east, _ = pymap3d.geodetic2ned(land[4], land[5], origin.alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m)
    n, e, _ = vehicle.model.position_ned
    assert math.hypot(n - north, e - east) <= 0.25  # on the plan's LAND item
