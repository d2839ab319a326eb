"""Spoofed HEARTBEATs and poisoned telemetry during lockstep flights: nothing a stranger or a bad frame says
flips a decision, reaches the loops or the clock estimate (docs/safety.md, "Spoofing and telemetry gates").

Two kinds of attacker.  A stranger: a UDP socket of its own sending raw pymavlink frames to the
companion's listening ports, with the vehicles' ids or others (the binding must ignore it, and send
it nothing).  A poisoned vehicle: frames written from the SITL vehicle's own socket, as a relay
(mavlink-router) or a broken estimator would deliver them -- they come from the bound system by
ids and address, so the telemetry gates, not the binding, must stop them.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Callable
from typing import Any

import numpy as np
import pytest
from companion_helpers import hover_mission, lockstep_flight, read_tlog, sent, with_duration
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.companion.control_tick import REJECTED_LOST_S
from autopilot.companion.runner import Companion, FlightPhase, FlightResult, Status
from sitl.faults import Faults, LinkFaults

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]

BOMB = 3e38  # finite as a float32
CLOCK_BOMB_MS = 0xFFFFFFF0
HOVER_ERROR_M = 0.05  # max |e_xy| of a hover flight's vehicles over the mission (clean: < 1 mm)
SILENT = LinkFaults.both(Faults(loss=1.0))
DISARMED_LAND = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (4 << 16) | (6 << 24))  # PX4 AUTO.LAND, armed clear


class Stranger(asyncio.DatagramProtocol):
    """A socket of its own: sends raw frames to the companion, keeps whatever the companion sends it."""

    def __init__(self) -> None:
        self.transport: asyncio.DatagramTransport | None = None
        self.received: list[Any] = []
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True

    def connection_made(self, transport: Any) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.received += [m for m in self._parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    def send(self, packet: bytes, address: Any) -> None:
        assert self.transport is not None
        self.transport.sendto(packet, address)


@contextlib.asynccontextmanager
async def stranger_socket() -> AsyncIterator[Stranger]:
    transport, stranger = await asyncio.get_running_loop().create_datagram_endpoint(
        Stranger, local_addr=("127.0.0.1", 0))
    try:
        yield stranger
    finally:
        transport.close()


def frame(message: Any, system_id: int, mavlink1: bool = False) -> bytes:
    return message.pack(mavlink.MAVLink(None, system_id, 1), force_mavlink1=mavlink1)


def spoofed_heartbeat(kind: int, system_id: int) -> bytes:
    """One of four spoofs: PX4 armed clear in AUTO.LAND; a MAVLink 1 ArduPilot submarine; a PX4 quad of
    another system; EXTENDED_SYS_STATE on the ground (what a disarm would need to agree with)."""
    base_mode, custom_mode = DISARMED_LAND
    px4 = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode,
                                            custom_mode, mavlink.MAV_STATE_STANDBY, 3)
    if kind == 0:
        return frame(px4, system_id)
    if kind == 1:
        submarine = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                      0, 0, mavlink.MAV_STATE_STANDBY, 3)
        return frame(submarine, system_id, mavlink1=True)
    if kind == 2:
        return frame(px4, system_id + 100)
    return frame(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_ON_GROUND), system_id)


async def tick_until_done(companion: Companion, flight: asyncio.Task[FlightResult],
                          each_tick: Callable[[int], None]) -> FlightResult:
    """``each_tick(k)`` before every loop tick until the flight ends; its result."""
    k = 0
    while not flight.done():
        each_tick(k)
        k += 1
        tick = asyncio.ensure_future(companion.next_tick())
        await asyncio.wait({tick, flight}, return_when=asyncio.FIRST_COMPLETED)
        tick.cancel()
        await asyncio.gather(tick, return_exceptions=True)
    return flight.result()


def mission_errors(result: FlightResult) -> dict[str, float]:
    for trace in result.traces:
        for value in vars(trace).values():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f":
                assert np.isfinite(value).all(), trace.name
    return {trace.name: float(np.max(trace.error_xy)) for trace in result.traces}


def poisoned_vehicle(sitl: Any, name: str) -> Callable[[bytes], None]:
    """Frames written from ``name``'s own SITL socket (past its link faults: a broken vehicle keeps talking)."""
    endpoint = sitl.server.vehicle(name).endpoint
    return endpoint._sendto


async def test_spoofed_heartbeats_from_a_stranger_change_no_decision(tmp_path) -> None:
    """On main the first armed-clear HEARTBEAT aborted the flight (and the submarine crashed the abort)."""
    mission = with_duration(hover_mission(), 4.0)
    async with lockstep_flight(mission, tmp_path) as (companion, _), stranger_socket() as stranger:
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: companion.phase is FlightPhase.STREAM, 60.0, "the stream phase")
        ports = [(c.target.connection.local_address, c.target.system_id) for c in companion.crafts]

        def spoof(k: int) -> None:
            for address, system_id in ports:
                stranger.send(spoofed_heartbeat(k % 4, system_id), address)

        result = await tick_until_done(companion, flight, spoof)
    assert result.outcome == "completed"
    assert all(c.status is Status.DONE for c in companion.crafts)
    errors = mission_errors(result)
    assert all(error < HOVER_ERROR_M for error in errors.values()), errors
    for craft in companion.crafts:
        assert result.link[craft.name]["rejected"]["impostor"] > 300  # 3/4 of the spoofs carry its ids
        setpoints = sent(read_tlog(tmp_path / f"{craft.name}.tlog"), "SET_ATTITUDE_TARGET")
        assert setpoints and {m.target_system for m in setpoints} == {craft.target.system_id}
    assert {m.get_type() for m in stranger.received} == {"HEARTBEAT"}  # our GCS HEARTBEAT, to every peer


async def bomb_f1(companion: Companion, send: Callable[[bytes], None], address: Any = None) -> None:
    """13 LOCAL_POSITION_NED frames of 3e38 with f1's ids and current boot time, over 5 ticks (50 ms)."""
    f1 = companion.craft("f1")
    for count in (3, 3, 3, 2, 2):
        position = f1.link.position_ned
        assert position is not None and position.time_boot_ms is not None
        bomb = mavlink.MAVLink_local_position_ned_message(position.time_boot_ms, *[BOMB] * 6)
        for _ in range(count):
            packet = frame(bomb, f1.target.system_id)
            send(packet) if address is None else send(packet, address)  # type: ignore[call-arg]
        await companion.next_tick()
        assert np.isfinite(companion.meas).all()


async def test_a_telemetry_bomb_is_rejected_and_counted_and_f1_keeps_its_slot(tmp_path) -> None:
    """On main the bomb saturated f1's tilt and it drifted ~24 m away, never flagged."""
    mission = with_duration(hover_mission(), 4.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl), stranger_socket() as stranger:
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: (companion.mission_time or 0.0) >= 1.0, 60.0, "mission t = 1 s")
        await bomb_f1(companion, stranger.send, companion.craft("f1").target.connection.local_address)
        await bomb_f1(companion, poisoned_vehicle(sitl, "f1"))
        result = await asyncio.wait_for(flight, 60.0)
    assert result.outcome == "completed"
    assert all(c.status is Status.DONE for c in companion.crafts)
    errors = mission_errors(result)
    assert errors["f1"] < HOVER_ERROR_M, errors
    rejected = result.link["f1"]["rejected"]
    assert rejected["impostor"] == 13 and rejected["envelope"] == 13


async def test_a_persistent_telemetry_bomb_loses_f1_within_half_a_second_and_the_others_continue(tmp_path) -> None:
    mission = with_duration(hover_mission("continue"), 4.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: (companion.mission_time or 0.0) >= 1.0, 60.0, "mission t = 1 s")
        f1, send = companion.craft("f1"), poisoned_vehicle(sitl, "f1")
        last = f1.link.position_ned
        assert last is not None and last.time_boot_ms is not None
        sitl.server.set_faults(SILENT, vehicle="f1")  # its real telemetry gone, only the bomb keeps coming
        started = companion.clock.now()

        def bomb() -> bool:
            send(frame(mavlink.MAVLink_local_position_ned_message(last.time_boot_ms, *[BOMB] * 6), f1.target.system_id))
            assert np.isfinite(companion.meas).all()
            return f1.status is Status.LOST

        await companion.wait_until(bomb, 0.5, "f1 to be lost")
        # Lost by the rejection rule (0.3 s), well before its silence would lose it (0.5 s).
        assert companion.clock.now() - started <= REJECTED_LOST_S + 2 * companion.dt
        assert companion.craft("leader").status is Status.CONTROLLED
        assert companion.craft("f2").status is Status.CONTROLLED
        result = await asyncio.wait_for(flight, 60.0)
    assert result.outcome == "lost: f1"  # follower_lost = "continue": the others flew on; the loss is reported
    assert result.link["f1"]["status"] == "lost" and result.link["f1"]["rejected"]["envelope"] >= 20
    errors = mission_errors(result)
    assert errors["leader"] < HOVER_ERROR_M and errors["f2"] < HOVER_ERROR_M, errors


async def test_a_timestamp_bomb_is_rejected_and_leaves_the_clock_offset_alone(tmp_path) -> None:
    """On main 13 ATTITUDE frames stamped 0xFFFFFFF0 moved the clock offset; 0.27 s later a NaN attitude
    raised ValueError and the flight died without metrics."""
    mission = with_duration(hover_mission(), 4.0)
    async with lockstep_flight(mission, tmp_path) as (companion, sitl):
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: (companion.mission_time or 0.0) >= 1.0, 60.0, "mission t = 1 s")
        f1, send = companion.craft("f1"), poisoned_vehicle(sitl, "f1")
        assert f1.clock_offset is not None
        before = f1.clock_offset.offset_s
        assert before is not None
        for count in (3, 3, 3, 2, 2):
            attitude = f1.link.attitude
            assert attitude is not None
            bomb = mavlink.MAVLink_attitude_message(CLOCK_BOMB_MS, attitude.roll, attitude.pitch, attitude.yaw,
                                                    *attitude.body_rates)
            for _ in range(count):
                send(frame(bomb, f1.target.system_id))
            await companion.next_tick()
        for _ in range(50):  # 0.5 s: well past the 0.27 s main needed to break
            await companion.next_tick()
            assert np.isfinite(companion.meas).all()
        assert f1.clock_offset.offset_s == pytest.approx(before, abs=1e-3)
        result = await asyncio.wait_for(flight, 60.0)
    assert result.outcome == "completed"
    assert result.link["f1"]["rejected"]["clock"] == 13
    errors = mission_errors(result)
    assert errors["f1"] < HOVER_ERROR_M, errors
