"""Decoding robustness: garbage is counted and dropped, valid packets still come through."""

from __future__ import annotations

import asyncio
import random

import pytest
from link_fake_autopilot import FakeAutopilot
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import Connection, MAVLinkMessage
from link.framing import FrameParser
from link.stats import ConnectionStats

GARBAGE = b"\x00\x01\x02noise\x10\x20"  # contains no MAVLink start marker (0xFD / 0xFE)


def packets(count: int) -> list[bytes]:
    encoder = mavlink.MAVLink(None, 1, 1)
    result = []
    for i in range(count):
        result.append(mavlink.MAVLink_attitude_message(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(encoder))
        encoder.seq += 1
    return result


def corrupt_crc(packet: bytes) -> bytes:
    return packet[:-1] + bytes([packet[-1] ^ 0xFF])


@pytest.mark.parametrize("chunk_size", [10_000, 7, 1])
def test_stream_garbage_between_packets_is_counted_and_dropped(chunk_size: int) -> None:
    stats = ConnectionStats()
    parser = FrameParser(stats)
    valid = packets(5)
    stream = GARBAGE + valid[0] + GARBAGE + valid[1] + corrupt_crc(valid[2]) + valid[3] + GARBAGE + valid[4]
    decoded: list[MAVLinkMessage] = []
    for start in range(0, len(stream), chunk_size):  # frames split across reads
        decoded += parser.feed(stream[start : start + chunk_size])
    assert [m.time_boot_ms for m in decoded] == [0, 1, 3, 4]
    assert stats.bad_bytes == 3 * len(GARBAGE) + len(valid[2])
    assert stats.rx_bytes == len(stream)
    if chunk_size > len(stream):
        assert stats.parse_errors == 4  # three garbage runs and one bad frame
    else:
        assert stats.parse_errors >= 4  # a garbage run split across reads counts once per read


def test_random_bytes_never_raise() -> None:
    stats = ConnectionStats()
    parser = FrameParser(stats)
    noise = random.Random(1234).randbytes(20_000)
    for start in range(0, len(noise), 97):
        parser.feed(noise[start : start + 97])
    parser.end_of_datagram()
    assert stats.bad_bytes > 0
    assert stats.parse_errors > 0
    (valid,) = packets(1)
    assert [m.get_type() for m in parser.feed(valid)] == ["ATTITUDE"]


@pytest.mark.asyncio
@pytest.mark.timeout(20)
async def test_garbage_datagrams_are_counted_and_valid_ones_delivered(
    connection: Connection, fake: FakeAutopilot
) -> None:
    fake.stop_heartbeat()
    attitudes: list[MAVLinkMessage] = []
    all_delivered = asyncio.Event()

    def on_message(message: MAVLinkMessage) -> None:
        if message.get_type() == "ATTITUDE":
            attitudes.append(message)
            if message.time_boot_ms == 99:
                all_delivered.set()

    connection.subscribe(on_message, system_id=fake.system_id)
    expected_bad = 0
    for i in range(5):
        valid = fake.pack(mavlink.MAVLink_attitude_message(i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        truncated = fake.pack(mavlink.MAVLink_attitude_message(1000 + i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))[:-4]
        bad_crc = corrupt_crc(fake.pack(mavlink.MAVLink_attitude_message(2000 + i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
        fake.send_raw(GARBAGE + valid + GARBAGE)  # garbage around a valid packet in one datagram
        fake.send_raw(truncated)  # partial frame at the end of a datagram
        fake.send_raw(bad_crc)
        fake.send_raw(random.Random(i).randbytes(300))  # pure noise, may contain start markers
        expected_bad += 2 * len(GARBAGE) + len(truncated) + len(bad_crc)
    fake.send(mavlink.MAVLink_attitude_message(99, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    await all_delivered.wait()
    assert [m.time_boot_ms for m in attitudes] == [0, 1, 2, 3, 4, 99]
    assert connection.stats.bad_bytes >= expected_bad
    assert connection.stats.parse_errors >= 5 * 4
