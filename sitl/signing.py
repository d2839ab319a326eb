"""MAVLink 2 signing of the emulated vehicles, on pymavlink's own implementation.

With a key (``formation sitl --signing-key FILE``) a vehicle signs everything it sends and
*requires* signing: its decoder drops unsigned packets, packets signed with another key and
replayed packets (a timestamp not newer than the last one accepted from the same
``(link id, system, component)``, pymavlink's check); the endpoint counts them by reason.  The
sitl package does not import ``link``, so the key-file rules (64 hex digits, else the SHA-256 of
a passphrase, as MAVProxy and QGroundControl derive it) are repeated here; ``tests`` check that
both read a file alike.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01: origin of signing timestamps, in 10 us units
_NEW_STREAM_SLACK = 6000 * 1000  # pymavlink accepts a new stream at most one minute behind its own timestamp
_HEX_DIGITS = frozenset("0123456789abcdefABCDEF")


class SigningKeyError(ValueError):
    """A key file that cannot be read or holds no key (one line naming the file)."""


def key_from_text(text: str) -> bytes:
    stripped = text.strip()
    if not stripped:
        raise SigningKeyError("empty signing key")
    if len(stripped) == 64 and set(stripped) <= _HEX_DIGITS:
        return bytes.fromhex(stripped)
    return hashlib.sha256(stripped.encode()).digest()


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise SigningKeyError(f"cannot read signing key file {os.fspath(path)}: {reason}") from None
    try:
        return key_from_text(text)
    except SigningKeyError:
        raise SigningKeyError(f"signing key file {os.fspath(path)} is empty") from None


def signing_timestamp(unix_s: float) -> int:
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


@dataclass
class SigningCounters:
    """Packets a signing vehicle refused, by reason (``endpoint.stats.signing``)."""

    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0

    @property
    def refused(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


class _Decoder(mavlink.MAVLink):
    """pymavlink's decoder, the signature check counted by reason; a bad signature does not move the
    stream's timestamp (pymavlink records it before comparing the signature; the spec does not)."""

    def __init__(self, state: Any, counters: SigningCounters) -> None:
        super().__init__(None)
        self.robust_parsing = True
        self.signing = state
        self._counters = counters

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        stream = (msgbuf[-13], srcSystem, srcComponent)
        before = self.signing.stream_timestamps.get(stream)
        own = self.signing.timestamp
        if super().check_signature(msgbuf, srcSystem, srcComponent):
            self._counters.accepted += 1
            return True
        low, high = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = low + (high << 32)
        if before is None:
            self.signing.stream_timestamps.pop(stream, None)
        else:
            self.signing.stream_timestamps[stream] = before
        if (timestamp <= before) if before is not None else (timestamp + _NEW_STREAM_SLACK < own):
            self._counters.replayed += 1
        else:
            self._counters.bad_signature += 1
        return False


class VehicleSigning:
    """One vehicle's signing: its key (replaceable by SETUP_SIGNING), receive state and counters."""

    def __init__(self, secret_key: bytes, counters: SigningCounters) -> None:
        self.counters = counters
        self._rx = mavlink.MAVLinkSigning()
        self._rx.timestamp = signing_timestamp(time.time())
        self.secret_key = secret_key

    @property
    def secret_key(self) -> bytes:
        return bytes(self._rx.secret_key)

    @secret_key.setter
    def secret_key(self, key: bytes) -> None:
        if len(key) != 32:
            raise ValueError(f"a MAVLink signing key has 32 bytes, got {len(key)}")
        self._rx.secret_key = bytes(key)
        self._rx.stream_timestamps.clear()  # streams signed with the old key start afresh

    def decoder(self) -> mavlink.MAVLink:
        return _Decoder(self._rx, self.counters)

    def count_refusal(self, bad: Any) -> bool:
        """Count ``bad`` (a MAVLink_bad_data) if it is an unsigned packet refused for want of a signature."""
        if getattr(bad, "reason", "") != "Invalid signature":
            return False
        data = bad.data
        if not (len(data) > 2 and data[0] == mavlink.PROTOCOL_MARKER_V2 and data[2] & mavlink.MAVLINK_IFLAG_SIGNED):
            self.counters.unsigned += 1
        return True

    def setup_encoder(self, encoder: Any, initial_timestamp: int = 0) -> None:
        """Sign everything ``encoder`` packs (link id 0), the timestamp at least the wall clock's."""
        encoder.signing.secret_key = self.secret_key
        encoder.signing.link_id = 0
        encoder.signing.sign_outgoing = True
        encoder.signing.timestamp = max(encoder.signing.timestamp, initial_timestamp, signing_timestamp(time.time()))

    @staticmethod
    def refresh(encoder: Any) -> None:
        if encoder.signing.sign_outgoing:
            encoder.signing.timestamp = max(encoder.signing.timestamp, signing_timestamp(time.time()))
