"""The divergence watchdog, hold-then-land, external mode changes and honest figures (lockstep bundled SITL)."""

from __future__ import annotations

import asyncio
import dataclasses
import io
import json

import numpy as np
import pytest
from companion_helpers import LOITER, hover_mission, lockstep_flight, with_duration
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from rich.console import Console

from autopilot.companion.cli import _report
from autopilot.companion.runner import Companion, FlyOptions, Status
from autopilot.mission import SafetyConfig
from autopilot.run_report import json_safe, run_metrics
from sitl.faults import Faults, LinkFaults
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]

SILENT = LinkFaults.both(Faults(loss=1.0))


async def until(companion: Companion, condition, what: str, timeout_s: float = 60.0) -> None:
    await companion.wait_until(condition, timeout_s, what)


def _finite_or_null(value) -> bool:
    if isinstance(value, dict):
        return all(_finite_or_null(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite_or_null(v) for v in value)
    return value is None or not isinstance(value, float) or np.isfinite(value)


def with_safety(mission, **safety):
    return dataclasses.replace(mission, safety=SafetyConfig(**safety))


async def test_a_vehicle_lost_for_a_moment_is_landed_after_the_hold_time(tmp_path) -> None:
    mission = with_safety(with_duration(hover_mission("continue"), 14.0), hold_then_land_s=4.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        sitl.server.set_faults(SILENT, vehicle="f1")
        await until(companion, lambda: companion.craft("f1").status is Status.LOST, "f1 to be lost", 2.0)
        sitl.server.set_faults(LinkFaults(), vehicle="f1")  # its link comes back: it hovers in hold
        f1 = sitl.server.vehicle("f1").firmware
        lost_at = companion.mission_time or 0.0
        await until(companion, lambda: f1.mode is Mode.AUTO_LOITER, "f1 to hold", 3.0)
        await until(companion, lambda: f1.mode is Mode.AUTO_LAND, "f1 to be landed after its hold", 8.0)
        assert (companion.mission_time or 0.0) - lost_at >= 4.0 - 0.6  # not before the hold time
        result = await flight
    assert result.outcome == "lost: f1"
    until_s = result.valid_until_s["f1"]
    assert until_s is not None and 0.9 < until_s < 1.6
    metrics = run_metrics(mission, result.traces)
    f1_metrics = metrics["vehicles"]["f1"]
    assert f1_metrics["valid_until_s"] == pytest.approx(until_s, abs=0.011)
    assert f1_metrics["rms_error_m"]["x"] < 0.05  # over its valid window only: not the hover after its loss
    assert _finite_or_null(json_safe(metrics))
    out = tmp_path / "report"
    _report(Console(file=io.StringIO()), result, None, out, plots=False)  # what `fly` prints and writes
    doc = json.loads((out / "metrics.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert doc["outcome"] == "lost: f1" and doc["valid_until_s"]["f1"] == pytest.approx(until_s)
    assert doc["results"]["ansts"]["vehicles"]["f1"]["valid_until_s"] == pytest.approx(until_s, abs=0.011)
    assert any("f1: held 4 s: landing" in event for event in doc["events"])


async def test_a_diverged_follower_holds_then_lands_and_the_flight_is_aborted(tmp_path) -> None:
    mission = with_safety(with_duration(hover_mission("continue"), 12.0), hold_then_land_s=2.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        f2 = companion.craft("f2")
        north, east, down = f2.state.origin
        f2.state.origin = (north + 8.0, east, down)  # its position estimate jumps 8 m: a diverged vehicle
        await until(companion, lambda: f2.status is not Status.CONTROLLED, "the watchdog", 0.2)
        firmware = sitl.server.vehicle("f2").firmware
        await until(companion, lambda: firmware.mode is Mode.AUTO_LOITER, "f2 to hold", 2.0)
        await until(companion, lambda: firmware.mode is Mode.AUTO_LAND, "f2 to land after its hold", 4.0)
        assert companion.craft("f1").status is Status.CONTROLLED  # follower_lost = "continue"
        result = await flight
    assert result.outcome.startswith("aborted: f2 tracking error 8.") and result.outcome.endswith("> 5 m")
    assert any("f2: tracking error" in event for event in result.events)


async def test_a_diverged_leader_holds_its_followers(tmp_path) -> None:
    mission = with_safety(with_duration(hover_mission(), 12.0), max_tracking_error_m=3.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        leader = companion.craft("leader")
        north, east, down = leader.state.origin
        leader.state.origin = (north, east + 4.0, down)
        result = await flight  # everyone held, then landed
        firmwares = [sitl.server.vehicle(n).firmware for n in ("leader", "f1", "f2")]
        assert all(fw.landed and not fw.armed for fw in firmwares), [(fw.mode, fw.landed) for fw in firmwares]
    assert result.outcome == "aborted: leader tracking error 4.00 m > 3 m"
    assert all(companion.craft(n).status is Status.DONE for n in ("leader", "f1", "f2"))


async def test_an_external_mode_change_releases_the_vehicle(tmp_path) -> None:
    mission = with_duration(hover_mission("continue"), 8.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 2.0, "the mission")
        vehicle = sitl.server.vehicle("f1")
        f1 = vehicle.firmware
        f1.access.allowed = (*f1.access.allowed, (254, None))  # an operator's GCS the vehicle obeys
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{vehicle.local_port}", source_system=254,
                                         dialect="common")  # another GCS on its own socket: not the companion
        try:
            gcs.mav.command_long_send(vehicle.sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0,
                                      mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *LOITER, 0, 0, 0, 0)
            await until(companion, lambda: f1.mode is Mode.AUTO_LOITER, "the GCS's hold", 1.0)
        finally:
            gcs.close()
        await until(companion, lambda: companion.craft("f1").stream is None, "f1 released", 2.0)
        assert companion.craft("leader").status is Status.CONTROLLED
        result = await flight
    assert result.outcome == "released: f1 (external mode change to AUTO.LOITER)"
    assert result.link["f1"]["status"] == "released"
    assert f1.mode is Mode.AUTO_LOITER  # never commanded again: it is someone else's now
    # The change (at t > 2 s) counts once two consecutive 1 Hz HEARTBEATs report it (link.heartbeats): within 2 s.
    assert result.valid_until_s["f1"] is not None and 2.0 <= result.valid_until_s["f1"] < 4.2


async def test_the_abort_path_never_raises_and_lands_the_others(tmp_path) -> None:
    mission = with_duration(hover_mission(), 30.0)
    async with lockstep_flight(mission, tmp_path, FlyOptions(gains="tuned")) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        broken = companion.craft("f1")

        async def refuse(*args, **kwargs):
            raise RuntimeError("a bug in one vehicle's abort")

        broken.link.command_long = refuse  # type: ignore[method-assign]
        flight.cancel()
        with pytest.raises(asyncio.CancelledError):
            await flight
        assert all(sitl.server.vehicle(n).firmware.mode is Mode.AUTO_LAND for n in ("leader", "f2"))
    assert companion.outcome.startswith("interrupted at t = ")
