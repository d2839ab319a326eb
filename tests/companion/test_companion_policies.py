"""Phases and policies against the lockstep bundled SITL: retransmission, cancel, lost vehicles, frames."""

from __future__ import annotations

import asyncio

import pytest
from companion_helpers import hover_mission, lockstep_flight, read_tlog, received, sent, with_duration
from pymavlink.dialects.v20 import common as mavlink

from autopilot.companion.runner import Companion, FlightPhase, FlyOptions, Status
from sitl.faults import Faults, LinkFaults
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(90)]

SILENT = LinkFaults.both(Faults(loss=1.0))


async def until(companion: Companion, condition, what: str, timeout_s: float = 60.0) -> None:
    """Companion ticks until ``condition()`` (companion time)."""
    await companion.wait_until(condition, timeout_s, what)


async def test_arm_is_retransmitted_when_its_ack_is_dropped(tmp_path) -> None:
    options = FlyOptions(gains="tuned", lost_after_s=30.0)  # lockstep: commands are re-sent after 0.1 s (wall)
    async with lockstep_flight(hover_mission(), tmp_path, options) as (companion, sitl):
        leader = sitl.server.vehicle("leader")
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: companion.phase is FlightPhase.STREAM, "streaming")
        sitl.server.set_faults(LinkFaults(downlink=Faults(loss=1.0)), vehicle="leader")  # its ACKs are lost
        await until(companion, lambda: leader.firmware.armed, "the leader to arm")
        sitl.server.set_faults(LinkFaults(), vehicle="leader")
        await until(companion, lambda: companion.phase is FlightPhase.APPROACH, "the approach")
        assert leader.firmware.stats.retransmissions >= 1  # answered from the ACK cache, not armed twice
        flight.cancel()
        with pytest.raises(asyncio.CancelledError):
            await flight
    arms = [m for m in sent(read_tlog(tmp_path / "leader.tlog"), "COMMAND_LONG")
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1.0]
    assert [m.confirmation for m in arms][:2] == [0, 1]


async def test_cancelling_the_flight_lands_every_vehicle_and_then_stops_its_setpoints(tmp_path) -> None:
    async with lockstep_flight(hover_mission(), tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        flight.cancel()  # what Ctrl-C does to `formation fly` (asyncio.run cancels its main task)
        with pytest.raises(asyncio.CancelledError):
            await flight
        firmwares = [v.firmware for v in sitl.server.vehicles]
        assert all(fw.mode is Mode.AUTO_LAND for fw in firmwares)
        assert all(c.stream is None and c.status is Status.LANDING for c in companion.crafts)
        for _ in range(200):  # no companion any more: the autopilots land and disarm on their own
            await sitl.server.advance(0.1)
            if not any(fw.armed for fw in firmwares):
                break
        assert all(fw.landed and not fw.armed for fw in firmwares)
    for name in ("leader", "f1", "f2"):  # mode first, then the stream stopped: never in OFFBOARD without setpoints
        messages = read_tlog(tmp_path / f"{name}.tlog")
        land = [m for m in sent(messages, "COMMAND_LONG") if m.command == mavlink.MAV_CMD_DO_SET_MODE and m.param3 == 6]
        ack = next(m for m in received(messages, "COMMAND_ACK")
                   if m.command == mavlink.MAV_CMD_DO_SET_MODE and m._timestamp >= land[0]._timestamp)
        last_setpoint = sent(messages, "SET_ATTITUDE_TARGET")[-1]
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert 0.0 <= ack._timestamp - last_setpoint._timestamp <= companion.dt


async def test_a_lost_follower_leaves_the_others_flying(tmp_path) -> None:
    mission = with_duration(hover_mission("continue"), 6.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        sitl.server.set_faults(SILENT, vehicle="f1")
        await until(companion, lambda: companion.craft("f1").status is Status.LOST, "f1 to be lost", 2.0)
        assert companion.craft("f1").stream is None
        assert companion.craft("leader").status is Status.CONTROLLED
        assert companion.craft("f2").status is Status.CONTROLLED
        f1 = sitl.server.vehicle("f1").firmware
        await until(companion, lambda: f1.mode is Mode.AUTO_LOITER, "f1's offboard-loss failsafe", 2.0)
        result = await flight
    assert result.outcome == "lost: f1"  # honest: not everyone completed (exit 1)
    assert companion.craft("leader").status is Status.DONE and companion.craft("f2").status is Status.DONE
    assert f1.armed and not f1.landed  # unreachable (its link is silent): held in the air by its own failsafe
    assert 0.9 < result.valid_until_s["f1"] < 1.6 and result.valid_until_s["leader"] is None


async def test_a_lost_follower_holds_everyone_when_the_mission_says_so(tmp_path) -> None:
    async with lockstep_flight(hover_mission("hold"), tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        sitl.server.set_faults(SILENT, vehicle="f2")
        await until(companion, lambda: companion.craft("leader").status is Status.HELD, "the leader to hold", 2.0)
        assert sitl.server.vehicle("leader").firmware.mode is Mode.AUTO_LOITER
        result = await flight
    assert result.outcome == "ended early: follower f2 lost"
    assert result.traces[0].t[-1] < 3.0  # the report covers what was flown in formation


async def test_a_lost_leader_puts_its_followers_on_hold(tmp_path) -> None:
    async with lockstep_flight(hover_mission(), tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await until(companion, lambda: (companion.mission_time or 0.0) > 1.0, "the mission")
        sitl.server.set_faults(SILENT, vehicle="leader")
        await until(companion, lambda: all(companion.craft(n).status is Status.HELD for n in ("f1", "f2")),
                    "the followers to hold", 2.0)
        assert all(sitl.server.vehicle(n).firmware.mode is Mode.AUTO_LOITER for n in ("f1", "f2"))
        result = await flight  # then the held followers are landed
    assert result.outcome == "ended early: leader leader lost"
    assert companion.craft("leader").status is Status.LOST
    assert all(companion.craft(n).status is Status.DONE for n in ("f1", "f2"))


async def test_origins_are_aligned_from_home_position_like_real_vehicles(tmp_path) -> None:
    mission = hover_mission()
    async with lockstep_flight(mission, tmp_path) as (_, sitl):
        companion = Companion(mission, sitl.targets, sitl.clock, FlyOptions(gains="tuned"))  # origins unknown
        timing = await companion.hold_on_ground(0.5)
        for craft in companion.crafts:
            assert craft.state.origin == pytest.approx(sitl.origins[craft.name], abs=0.02)
        assert all(not v.firmware.armed for v in sitl.server.vehicles)
    assert len(timing.tick) == pytest.approx(50, abs=2) and max(timing.lateness) == 0.0
