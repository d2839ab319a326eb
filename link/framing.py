"""Byte stream to MAVLink message decoding that never raises on bad input."""

from __future__ import annotations

import logging

from .dialect import MAVLinkMessage, mavlink
from .signing import Signing
from .stats import ConnectionStats

__all__ = ["FrameParser"]

_log = logging.getLogger(__name__)


class FrameParser:
    """Incremental MAVLink decoder built on pymavlink's robust parser.

    Garbage, frames with a bad CRC or length and unknown message ids are
    counted in ``stats`` and dropped; only valid, known messages are returned.
    With ``signing``, packets not validly signed with its key are dropped too
    and counted in ``signing.stats`` (not as garbage).
    """

    def __init__(self, stats: ConnectionStats, signing: Signing | None = None) -> None:
        self._stats = stats
        self._signing = signing
        self._mav = self._new_decoder()

    def feed(self, data: bytes) -> list[MAVLinkMessage]:
        """Decode ``data`` (any chunk of the byte stream) into complete messages."""
        self._stats.rx_bytes += len(data)
        try:
            decoded = self._mav.parse_buffer(data) or []
        except Exception:  # robust mode should not raise; a malformed frame must still never kill the receive path
            _log.exception("pymavlink raised while parsing; resetting the decoder")
            self._drop_buffered()
            return []
        messages: list[MAVLinkMessage] = []
        for message in decoded:
            if isinstance(message, mavlink.MAVLink_bad_data):
                if self._signing is not None and self._signing.count_refusal(message):
                    continue
                self._stats.bad_bytes += len(message.data)
                self._stats.parse_errors += 1
            elif isinstance(message, mavlink.MAVLink_unknown):
                self._stats.unknown_messages += 1
            else:
                messages.append(message)
        return messages

    def end_of_datagram(self) -> None:
        """Discard a partial frame left at the end of a datagram: MAVLink frames never span datagrams."""
        if self._mav.buf_len():
            self._drop_buffered()

    def _drop_buffered(self) -> None:
        self._stats.bad_bytes += self._mav.buf_len()
        self._stats.parse_errors += 1
        self._mav = self._new_decoder()

    def _new_decoder(self) -> mavlink.MAVLink:
        if self._signing is not None:
            return self._signing.decoder()
        decoder = mavlink.MAVLink(None)
        decoder.robust_parsing = True
        return decoder
