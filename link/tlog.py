"""Telemetry log (.tlog) recording of raw MAVLink traffic.

A .tlog is a plain concatenation of records, each an 8-byte big-endian count
of microseconds since the Unix epoch followed by one raw MAVLink packet.
pymavlink (``mavutil.mavlink_connection(path)``), mavlogdump.py, MAVProxy and
QGroundControl read it.
"""

from __future__ import annotations

import os
import struct
import time
import weakref
from collections.abc import Callable
from types import TracebackType
from typing import Protocol

__all__ = ["PacketRecorder", "TlogRecorder"]

_TIMESTAMP = struct.Struct(">Q")


class PacketRecorder(Protocol):
    """Anything a :class:`~link.connection.Connection` can log raw packets to."""

    def record(self, packet: bytes) -> None:
        """Log one raw MAVLink packet."""

    def close(self) -> None:
        """Flush and release the log."""


class TlogRecorder:
    """Append every packet, in both directions, to a .tlog file.

    ``clock`` returns seconds since the Unix epoch (default: wall clock) and
    stamps each record.  Data reaches the OS at least every
    ``flush_interval_s`` of traffic or every ``flush_every`` packets, so an
    interrupted process loses at most that much; a normal interpreter exit
    (including an uncaught exception) flushes everything.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        clock: Callable[[], float] = time.time,
        flush_interval_s: float = 1.0,
        flush_every: int = 200,
    ) -> None:
        self.path = os.fspath(path)
        self.packets_written = 0
        self._clock = clock
        self._flush_interval_s = flush_interval_s
        self._flush_every = flush_every
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close() or the finalizer below
        self._finalizer = weakref.finalize(self, self._file.close)
        self._unflushed = 0
        self._last_flush = time.monotonic()

    def record(self, packet: bytes) -> None:
        """Write one timestamped packet."""
        self._file.write(_TIMESTAMP.pack(round(self._clock() * 1e6)) + packet)
        self.packets_written += 1
        self._unflushed += 1
        if self._unflushed >= self._flush_every or time.monotonic() - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Push buffered records to the OS."""
        self._file.flush()
        self._unflushed = 0
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        self._finalizer()

    @property
    def closed(self) -> bool:
        return self._file.closed

    def __enter__(self) -> TlogRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
