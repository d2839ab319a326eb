"""MAVLink 2 message signing on pymavlink's own implementation (``MAVLink.signing``).

A :class:`Signing` holds the 32-byte secret key and the link id of one connection.  It turns a
pymavlink encoder into one that signs every packet (``sign_outgoing``, the timestamp in 10 us
units since 2015-01-01 as the MAVLink signing spec and ``mavutil.setup_signing`` use, kept at
least at the wall clock) and gives the decoder a :class:`SigningDecoder` that *requires* signed
packets: unsigned packets, packets whose signature does not match the key and replayed packets
(a timestamp not newer than the last one accepted from the same ``(link id, system, component)``)
are dropped by pymavlink's check and counted in :class:`SigningStats`.

Key files (``--signing-key FILE``) hold 64 hexadecimal characters (the secret itself) or a
passphrase whose SHA-256 is the secret, as MAVProxy's ``signing setup`` and QGroundControl
derive it.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .dialect import mavlink

__all__ = [
    "KEY_FILE_ENV",
    "SIGNING_EPOCH_UNIX_S",
    "Signing",
    "SigningDecoder",
    "SigningKeyError",
    "SigningStats",
    "is_signature_refusal",
    "is_signed",
    "key_from_text",
    "read_key_file",
    "signing_timestamp",
]

KEY_FILE_ENV = "MAVFORMATION_SIGNING_KEY_FILE"
"""Environment variable naming the key file when ``--signing-key`` is not given."""

SIGNING_EPOCH_UNIX_S = 1420070400
"""2015-01-01T00:00:00Z: the origin of MAVLink signing timestamps (10 us units)."""

_NEW_STREAM_SLACK = 6000 * 1000  # pymavlink accepts a new stream at most one minute behind its own timestamp
_HEX_DIGITS = frozenset("0123456789abcdefABCDEF")


class SigningKeyError(ValueError):
    """A key file that cannot be read or holds no key; the message is one line naming the file."""


def key_from_text(text: str) -> bytes:
    """The 32-byte secret from a key file's text: 64 hex digits, else the SHA-256 of the passphrase."""
    stripped = text.strip()
    if not stripped:
        raise SigningKeyError("empty signing key")
    if len(stripped) == 64 and set(stripped) <= _HEX_DIGITS:
        return bytes.fromhex(stripped)
    return hashlib.sha256(stripped.encode()).digest()


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The secret held by the key file at ``path``; :class:`SigningKeyError` (one line) if it has none."""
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
    """A MAVLink signing timestamp (10 us units since 2015-01-01) for a Unix time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


@dataclass(slots=True)
class SigningStats:
    """Packets refused by the signature check, by reason, and signed packets accepted."""

    accepted: int = 0
    unsigned: int = 0  # MAVLink 1 or unsigned MAVLink 2 packets
    bad_signature: int = 0  # signed with another key (or corrupted)
    replayed: int = 0  # timestamp not newer than the stream's last (a resent packet), or a stale new stream

    @property
    def refused(self) -> int:
        return self.unsigned + self.bad_signature + self.replayed


class SigningDecoder(mavlink.MAVLink):  # type: ignore[misc]
    """pymavlink's decoder with the signature check counted by reason.

    pymavlink records a stream's timestamp before it compares the signature, so a packet with a
    wrong signature and a far-future timestamp would lock the genuine stream out; the MAVLink
    spec updates the timestamp only for a valid signature, which this restores.
    """

    def __init__(self, state: Any, stats: SigningStats) -> None:
        super().__init__(None)
        self.robust_parsing = True
        self.signing = state  # shared by every decoder of the link: the stream timestamps persist
        self._signing_stats = stats

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        stream = (msgbuf[-13], srcSystem, srcComponent)
        before = self.signing.stream_timestamps.get(stream)
        own = self.signing.timestamp
        if bool(super().check_signature(msgbuf, srcSystem, srcComponent)):
            self._signing_stats.accepted += 1
            return True
        low, high = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = low + (high << 32)
        if before is None:
            self.signing.stream_timestamps.pop(stream, None)
        else:
            self.signing.stream_timestamps[stream] = before
        stale = timestamp <= before if before is not None else timestamp + _NEW_STREAM_SLACK < own
        if stale:
            self._signing_stats.replayed += 1
        else:
            self._signing_stats.bad_signature += 1
        return False


def is_signature_refusal(bad: Any) -> bool:
    """``bad`` (a ``MAVLink_bad_data``) is a whole packet refused by the signature check."""
    return getattr(bad, "reason", "") == "Invalid signature"


def is_signed(packet: bytes | bytearray) -> bool:
    """``packet`` is a MAVLink 2 packet with the signed flag."""
    return len(packet) > 2 and packet[0] == mavlink.PROTOCOL_MARKER_V2 and \
        bool(packet[2] & mavlink.MAVLINK_IFLAG_SIGNED)


class Signing:
    """The signing configuration of one link: key, link id and the receive-side state and counters."""

    def __init__(self, secret_key: bytes, link_id: int = 0) -> None:
        if len(secret_key) != 32:
            raise ValueError(f"a MAVLink signing key has 32 bytes, got {len(secret_key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id must be 0-255, got {link_id}")
        self.secret_key = bytes(secret_key)
        self.link_id = link_id
        self.stats = SigningStats()
        self._rx = mavlink.MAVLinkSigning()
        self._rx.secret_key = self.secret_key
        self._rx.timestamp = signing_timestamp(time.time())

    def setup_encoder(self, encoder: Any) -> None:
        """Make ``encoder`` (a pymavlink ``MAVLink``) sign everything it packs."""
        encoder.signing.secret_key = self.secret_key
        encoder.signing.link_id = self.link_id
        encoder.signing.sign_outgoing = True
        encoder.signing.timestamp = max(encoder.signing.timestamp, signing_timestamp(time.time()))

    @staticmethod
    def refresh(encoder: Any) -> None:
        """Keep ``encoder``'s timestamp at least at the wall clock (it also grows by one per packet)."""
        encoder.signing.timestamp = max(encoder.signing.timestamp, signing_timestamp(time.time()))

    def decoder(self) -> SigningDecoder:
        """A decoder that drops (and counts) every packet not validly signed with the key."""
        return SigningDecoder(self._rx, self.stats)

    def count_refusal(self, bad: Any) -> bool:
        """Count ``bad`` if it is an unsigned packet refused for want of a signature; whether it was a refusal."""
        if not is_signature_refusal(bad):
            return False
        if not is_signed(bad.data):
            self.stats.unsigned += 1
        return True
