"""TlogRecorder: both directions, readable by pymavlink, flushed on close and periodically."""

from __future__ import annotations

import itertools
import struct
from pathlib import Path

import pytest
from link_fake_autopilot import LOOPBACK, FakeAutopilot
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import TlogRecorder, Vehicle, open_connection

EPOCH_S = 1_700_000_000.0


def read_tlog(path: Path) -> list[tuple[str, int, float]]:
    log = mavutil.mavlink_connection(str(path))
    records = []
    while (message := log.recv_match()) is not None:
        records.append((message.get_type(), message.get_srcSystem(), message._timestamp))
    log.close()
    return records


@pytest.mark.asyncio
@pytest.mark.timeout(20)
async def test_tlog_records_both_directions_readable_by_pymavlink(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    ticks = itertools.count()
    recorder = TlogRecorder(path, clock=lambda: EPOCH_S + next(ticks))
    connection = await open_connection(f"udpin://{LOOPBACK}:0", recorder=recorder)
    fake = FakeAutopilot(heartbeat_hz=0)
    await fake.start_udp(remote=connection.local_address)
    try:
        vehicle = Vehicle(connection)
        fake.send(fake.heartbeat_message())
        await vehicle.wait_for(lambda v: v.heartbeat is not None, 5, "HEARTBEAT")
        await vehicle.arm()  # COMMAND_LONG out, COMMAND_ACK + HEARTBEAT in
        fake.send(fake.heartbeat_message())  # a change of arming state counts once seen twice in a row
        await vehicle.wait_armed(True, 5)
    finally:
        await fake.close()
        await connection.close()
    assert recorder.closed

    records = read_tlog(path)
    assert [(kind, source) for kind, source, _ in records] == [
        ("HEARTBEAT", 1),
        ("COMMAND_LONG", 200),  # the companion identity (link.COMPANION)
        ("COMMAND_ACK", 1),
        ("HEARTBEAT", 1),
        ("HEARTBEAT", 1),
    ]
    assert [stamp for _, _, stamp in records] == pytest.approx([EPOCH_S + i for i in range(5)])


def test_record_layout_and_periodic_flush(tmp_path: Path) -> None:
    path = tmp_path / "raw.tlog"
    packet = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 255, 190))
    with TlogRecorder(path, clock=lambda: 1.5, flush_every=2, flush_interval_s=3600) as recorder:
        recorder.record(packet)
        assert path.read_bytes() == b""  # buffered
        recorder.record(packet)
        assert path.read_bytes() == 2 * (struct.pack(">Q", 1_500_000) + packet)  # flushed after 2 packets
        recorder.record(packet)
    assert len(path.read_bytes()) == 3 * (8 + len(packet))
    assert recorder.packets_written == 3
    recorder.close()  # idempotent


def test_time_based_flush(tmp_path: Path) -> None:
    path = tmp_path / "timed.tlog"
    with TlogRecorder(path, flush_every=10**6, flush_interval_s=0.0) as recorder:
        recorder.record(b"\xfd")
        assert path.stat().st_size == 9
