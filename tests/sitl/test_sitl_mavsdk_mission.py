"""MAVSDK's ``mission`` plugin against the SITL at real time (MAVSDK runs on wall time).

As MAVSDK-Python's examples/mission.py does it: upload a plan, arm, start, follow
``mission_progress`` to the end; here also download it back and land at its last item.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace

import pytest
from sitl_harness import LOOPBACK, free_port_block, wait_until

from sitl.clock import RealTime
from sitl.modes import Mode
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan  # noqa: E402

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]

M_PER_DEG_LAT = 111_320.0


def survey(lat0: float, lon0: float) -> list[MissionItem]:
    """A small lawnmower: 5 waypoints 4 m apart at 3 m, the last one a landing."""
    east = 1.0 / (M_PER_DEG_LAT * math.cos(math.radians(lat0)))
    legs = [(4.0, 0.0), (4.0, 4.0), (0.0, 4.0), (0.0, 8.0), (4.0, 8.0)]
    items = []
    for k, (n, e) in enumerate(legs):
        action = MissionItem.VehicleAction.LAND if k == len(legs) - 1 else MissionItem.VehicleAction.NONE
        lat, lon = round(lat0 + n / M_PER_DEG_LAT, 7), round(lon0 + e * east, 7)  # degE7, as MISSION_ITEM_INT
        # camera_photo_interval_s 1.0: what MAVSDK's download reports for an item without a camera action
        items.append(
            MissionItem(
                lat,
                lon,
                3.0,
                4.0,
                True,
                float("nan"),
                float("nan"),
                MissionItem.CameraAction.NONE,
                float("nan"),
                1.0,
                1.0,
                float("nan"),
                float("nan"),
                action,
            )
        )
    return items


FIELDS = (
    "latitude_deg",
    "longitude_deg",
    "relative_altitude_m",
    "speed_m_s",
    "is_fly_through",
    "gimbal_pitch_deg",
    "gimbal_yaw_deg",
    "camera_action",
    "loiter_time_s",
    "camera_photo_interval_s",
    "acceptance_radius_m",
    "yaw_deg",
    "camera_photo_distance_m",
    "vehicle_action",
)


def fields(item: MissionItem) -> tuple[object, ...]:
    """A MissionItem's fields, NaN as None (MissionItem's == compares NaN as different), lat/lon in degE7."""
    values = [getattr(item, name) for name in FIELDS]
    values[0], values[1] = round(values[0] * 1e7), round(values[1] * 1e7)
    return tuple(None if isinstance(v, float) and math.isnan(v) else v for v in values)


async def test_mavsdk_uploads_downloads_flies_and_lands_a_survey() -> None:
    base = free_port_block(1)
    config = replace(SitlConfig(), clock=RealTime(1.0), ports=Ports(remote_base=base, local_base=0, bind_host=LOOPBACK))
    async with SitlServer([parse_vehicle_spec("quad:alpha")], config) as server:
        vehicle = server.vehicles[0]
        fw = vehicle.firmware
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
            await sdk.add_any_connection(f"udpin://{LOOPBACK}:{vehicle.remote[1]}")
            system = await sdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            mission, action = MissionAsync(system), ActionAsync(system)
            lat0, lon0, _ = server.config.origin.to_geodetic(vehicle.model.position_ned)
            items = survey(lat0, lon0)
            async with asyncio.timeout(20):
                await mission.set_return_to_launch_after_mission(False)
                await mission.upload_mission(MissionPlan(items))
            assert len(fw.mission.plans[0]) >= 5
            async with asyncio.timeout(20):
                back = await mission.download_mission()
            assert [fields(m) for m in back.mission_items] == [fields(m) for m in items]

            await action.arm()
            await mission.start_mission()
            await wait_until(lambda: fw.mode is Mode.AUTO_MISSION, 5.0, "AUTO.MISSION")
            seen = []
            async with asyncio.timeout(60):
                async for progress in mission.subscribe_mission_progress():
                    seen.append(progress.current)
                    if progress.current == progress.total == len(items):
                        break
            assert seen == sorted(seen) and seen[-1] == len(items)
            async with asyncio.timeout(10):
                assert await mission.is_mission_finished()
            await wait_until(lambda: fw.landed, 20.0, "landed at the last item")
            n, e, _ = vehicle.model.position_ned
            assert math.hypot(n - 4.0, e - 8.0) <= 0.25  # on the last item (measured 0.03 m)
            await wait_until(lambda: not fw.armed, 10.0, "auto-disarm")
