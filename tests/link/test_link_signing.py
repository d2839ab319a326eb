"""link.signing: a signing Connection against a raw pymavlink peer signing as ``mavutil.setup_signing`` does."""

from __future__ import annotations

import asyncio
import hashlib
import socket
import time
from collections.abc import AsyncIterator

import pytest
import pytest_asyncio
from link_fake_autopilot import LOOPBACK
from link_test_helpers import leaked_tasks

from link import Connection, mavlink, open_connection
from link.signing import Signing, signing_timestamp

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]

KEY = hashlib.sha256(b"link test").digest()


class Peer:
    """A raw UDP socket with a pymavlink MAVLink object (system 1, component 1)."""

    def __init__(self, target: tuple[str, int], key: bytes | None, link_id: int = 3) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.setblocking(False)
        self.target = target
        self.mav = mavlink.MAVLink(None, 1, 1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing_timestamp(time.time())

    def pack(self, message: mavlink.MAVLink_message) -> bytes:
        data = bytes(message.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def send(self, message: mavlink.MAVLink_message) -> bytes:
        data = self.pack(message)
        self.sock.sendto(data, self.target)
        return data

    async def receive(self) -> bytes:
        return await asyncio.get_running_loop().sock_recv(self.sock, 65535)


def ping(seq: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_ping_message(seq, seq, 0, 0)


def statustext(text: str) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, text.encode(), 0, 0)


@pytest_asyncio.fixture
async def signed() -> AsyncIterator[Connection]:
    conn = await open_connection(f"udpin://{LOOPBACK}:0", signing=Signing(KEY, link_id=5))
    yield conn
    await conn.close()
    assert leaked_tasks() == []


def peer(conn: Connection, key: bytes | None = KEY, link_id: int = 3) -> Peer:
    address = conn.local_address
    assert address is not None
    return Peer((LOOPBACK, address[1]), key, link_id)


async def test_everything_sent_is_signed_with_the_key(signed: Connection) -> None:
    p = peer(signed)
    p.send(ping(1))
    await signed.wait_message("PING", timeout=5)
    assert signed.send(statustext("signed"), target=(1, 1))
    data = await p.receive()
    decoder = mavlink.MAVLink(None)
    decoder.signing.secret_key = KEY  # pymavlink refuses what is not signed with the key
    (message,) = decoder.parse_buffer(data)
    assert message.get_type() == "STATUSTEXT" and message.get_signed() and message.get_link_id() == 5
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = hashlib.sha256(b"other").digest()
    with pytest.raises(mavlink.MAVError):
        wrong.parse_buffer(data)
    assert signed.signing is not None and signed.signing.stats.accepted == 1


async def test_unsigned_wrong_key_and_replayed_packets_are_dropped_and_counted(signed: Connection) -> None:
    good, stranger = peer(signed), peer(signed, key=None)
    forger = peer(signed, key=hashlib.sha256(b"forger").digest())
    forger.mav.signing.timestamp = good.mav.signing.timestamp + 10**9  # in the future, same stream as `good`
    seen: list[str] = []
    signed.subscribe(lambda m: seen.append(m.get_type()))
    first = good.send(ping(1))
    await signed.wait_message("PING", timeout=5)
    stranger.send(statustext("unsigned"))
    forger.send(statustext("forged"))
    good.sock.sendto(first, good.target)  # replayed
    good.send(ping(2))
    await signed.wait_message("PING", predicate=lambda m: m.seq == 2, timeout=5)
    assert seen == ["PING", "PING"]
    stats = signed.signing.stats if signed.signing is not None else None
    assert stats is not None
    assert (stats.accepted, stats.unsigned, stats.bad_signature, stats.replayed) == (2, 1, 1, 1)
    assert signed.stats.parse_errors == 0 and signed.stats.bad_bytes == 0  # refusals are not garbage


async def test_signing_timestamps_grow_and_follow_the_wall_clock() -> None:
    signing = Signing(KEY)
    encoder = mavlink.MAVLink(None, 255, 190)
    signing.setup_encoder(encoder)
    start = encoder.signing.timestamp
    assert abs(start - signing_timestamp(time.time())) < 100_000
    for _ in range(3):
        ping(0).pack(encoder)
    assert encoder.signing.timestamp == start + 3


async def test_signing_needs_a_32_byte_key_and_a_link_id_byte() -> None:
    with pytest.raises(ValueError, match="32 bytes"):
        Signing(b"short")
    with pytest.raises(ValueError, match="link id"):
        Signing(KEY, link_id=256)
