"""The real-time bundled SITL in a process of its own (``formation fly`` without URLs, not in lockstep).

The vehicles of one mission run in one child process (``python -m autopilot.companion.sitl_process``:
a fresh interpreter, handed its vehicles and configuration pickled over a pipe) on their own event
loop and clock (``RealTime``,
``speedup`` x wall time): the SITL's work no longer shares the companion's event loop, so each
gets a core.  The companion reaches the vehicles over loopback UDP exactly as real PX4s (its
``udpin`` ports; the child binds free ports and sends to them).

Two things cross the process boundary besides MAVLink:

* simulation time: the child publishes its tick count in shared memory (an unlinked temporary
  file both map) after every tick (after
  that tick's telemetry was sent), so the companion's clock (``ProcessClock``) is the
  simulation's, as in one process: a SITL that falls behind slows the references down with it.
* wake-ups: the companion writes the tick it waits for into shared memory; the child sends one
  byte on a pipe when it has run that tick, so the loop sleeps in epoll instead of spinning.

Endings: ``stop`` asks the child to stop (it answers with its statistics), then terminates and
kills it if it does not exit; the child ignores SIGINT (Ctrl-C in a terminal reaches the whole
process group: the companion still needs its vehicles to land them) and stops by itself when the
parent's end of the control pipe closes (the parent died).  A child that exits while the flight
runs raises ``SitlProcessError`` in the clock's waits (the flight ends with a one-line error).
"""

from __future__ import annotations

import asyncio
import contextlib
import mmap
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sitl.clock import RealTime
from sitl.config import VehicleSpec
from sitl.server import SitlConfig, SitlServer

from .errors import FlightError

START_TIMEOUT_S = 120.0  # imports and numba's cached kernels; a cold cache compiles for a minute
STOP_TIMEOUT_S = 5.0
NEVER = 2**62  # no wake-up wanted
TICKS, WAKE_AT, SENT = 0, 1, 2  # the shared int64 slots; SENT + i: datagrams vehicle i has sent
MAX_READ_YIELDS = 1000  # event-loop turns after a wake-up, at most (one datagram per socket per turn)
PROFILE_ENV = "MAVFORMATION_SITL_PROFILE"  # a path: the child runs under cProfile and writes its stats there
PACKAGE_ROOT = Path(__file__).resolve().parents[2]  # the child imports this very code


class SitlProcessError(FlightError):
    """The SITL process did not start, or exited while it was flown."""


@dataclass
class SitlStats:
    dropped_ticks: int = 0
    ticks: int = 0
    cpu_s: float = 0.0  # the child's CPU time from ready to stop
    wall_s: float = 0.0
    exitcode: int | None = None


class SitlProcess:
    """A running SITL child process; ``start_sitl_process`` starts one."""

    def __init__(self, process: subprocess.Popen[bytes], control: Connection, status: Connection, wake: Connection,
                 shared: Any, tick_s: float, speedup: float) -> None:
        self.process = process
        self._control = control  # to the child: its setup, then "stop"
        self._status = status  # from the child: "ready" / "error" / "stats"; EOF when it exits
        self._wake = wake  # from the child: one byte when it has run the tick asked for
        self._shared = shared  # int64[2 + n]: the child's tick count, the tick to wake us at, datagrams sent
        self._read = [0] * (len(shared) - SENT)  # datagrams sent per vehicle at the last wake-up
        self.tick_s = tick_s
        self.speedup = speedup
        self.unix_epoch_s = 0.0
        self.stats = SitlStats()
        self._stopped = False

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def ticks(self) -> int:
        return int(self._shared[TICKS])

    def unread(self) -> int:
        """Most datagrams one vehicle has sent since the last call (as many loop turns read them all)."""
        sent = [int(n) for n in self._shared[SENT:]]
        most = max(n - r for n, r in zip(sent, self._read, strict=True))
        self._read = sent
        return most

    def exited(self) -> bool:
        return self.process.poll() is not None

    def dead_error(self) -> SitlProcessError:
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(1.0)
        return SitlProcessError(f"the bundled SITL process (pid {self.pid}) exited with code "
                                f"{self.process.returncode} during the flight")

    async def wait_tick(self, tick: int) -> None:
        """Return once the child has run ``tick`` (woken by its pipe; raises if it exits)."""
        loop = asyncio.get_running_loop()
        while self.ticks < tick:
            try:
                while self._wake.poll():  # stale wake-ups of earlier waits
                    self._wake.recv_bytes()
            except (EOFError, OSError):  # the child closed it: it exited
                raise self.dead_error() from None
            self._shared[WAKE_AT] = tick
            if self.ticks >= tick:
                break
            woken = loop.create_future()
            fds = (self._wake.fileno(), self._status.fileno())  # status: readable at the child's exit (EOF)
            for fd in fds:
                loop.add_reader(fd, _set_once, woken)
            try:
                await woken
            finally:
                for fd in fds:
                    loop.remove_reader(fd)
            if self.ticks < tick and self._status.poll():  # it sends nothing while it runs: EOF, it exited
                raise self.dead_error()
        self._shared[WAKE_AT] = NEVER

    async def ready(self, timeout_s: float) -> None:
        """Wait for the child's ports and kernels; ``SitlProcessError`` (one line) if it fails."""
        loop = asyncio.get_running_loop()
        ok = await loop.run_in_executor(None, self._status.poll, timeout_s)
        try:
            kind, value = self._status.recv() if ok else ("timeout", 0)
        except (EOFError, OSError):
            kind, value = "exit", 0
        if kind == "ready":
            self.unix_epoch_s = value * 1e-6
            return
        if kind == "error":
            reason = value
        elif kind == "timeout":
            reason = f"it was not ready within {timeout_s:g} s"
        else:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(STOP_TIMEOUT_S)
            reason = f"it exited with code {self.process.returncode}"
        raise SitlProcessError(f"the bundled SITL process did not start: {reason}")

    async def stop(self) -> SitlStats:
        """Stop the child (asked, then SIGTERM, then SIGKILL) and reap it; idempotent."""
        if self._stopped:
            return self.stats
        self._stopped = True
        loop = asyncio.get_running_loop()
        try:
            await loop.run_in_executor(None, self._ask_to_stop)
        finally:
            self._reap()
        return self.stats

    def _ask_to_stop(self) -> None:
        with contextlib.suppress(OSError, EOFError, ValueError):  # the child is gone already
            if not self.exited():
                self._control.send(("stop", None))
            while self._status.poll(STOP_TIMEOUT_S):
                kind, value = self._status.recv()
                if kind == "stats":
                    self.stats = SitlStats(**value)
                    break

    def _reap(self) -> None:
        """Wait for the child; SIGTERM it, then SIGKILL, if it does not exit (never leaves an orphan)."""
        process = self.process
        try:
            process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.terminate()
            try:
                process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        finally:
            if process.poll() is None:  # interrupted while waiting (Ctrl-C): do not leave it behind
                process.kill()
                process.wait()
            for connection in (self._control, self._status, self._wake):
                connection.close()
        self.stats.exitcode = process.returncode


def _set_once(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


async def start_sitl_process(specs: Sequence[VehicleSpec], config: SitlConfig,
                             timeout_s: float = START_TIMEOUT_S) -> SitlProcess:
    """``specs`` on a ``config.clock = RealTime`` SITL in a child process, ready (ports bound) on return."""
    if not isinstance(config.clock, RealTime):
        raise ValueError("the SITL process runs in real time (lockstep shares the companion's clock)")
    size = 8 * (SENT + len(specs))
    with tempfile.TemporaryFile() as shm_file:  # unlinked at once: only the two mappings keep it
        shm_file.truncate(size)
        shared = memoryview(mmap.mmap(shm_file.fileno(), size))
        ints = shared.cast("q")
        ints[TICKS], ints[WAKE_AT] = 0, NEVER
        control_r, control_w = os.pipe()
        status_r, status_w = os.pipe()
        wake_r, wake_w = os.pipe()
        child_fds = (shm_file.fileno(), control_r, status_w, wake_w)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(PACKAGE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
        try:
            command = [sys.executable, "-m", __name__, *map(str, child_fds)]
            process = subprocess.Popen(command, pass_fds=child_fds, stdin=subprocess.DEVNULL,  # noqa: ASYNC220 - starts at once
                                       stdout=subprocess.DEVNULL, env=env)
        finally:
            for fd in (control_r, status_w, wake_w):
                os.close(fd)
    sitl = SitlProcess(process, Connection(control_w, readable=False), Connection(status_r, writable=False),
                       Connection(wake_r, writable=False), ints, config.tick_s, config.clock.speedup)
    try:
        with contextlib.suppress(OSError):  # it exited already: ``ready`` says how
            sitl._control.send((list(specs), config))
        await sitl.ready(timeout_s)
    except BaseException:
        await sitl.stop()
        raise
    return sitl


class ProcessClock:
    """Companion time = the SITL process's simulation time (``speedup`` x wall time while it keeps up).

    ``now`` reads the child's tick count, ``sleep_until`` waits (in epoll, no spin) until the child
    has run the tick of the deadline.  If the child exits meanwhile, ``on_sitl_exit`` is told (the
    flight aborts: ``bundled``) and time goes on as ``speedup`` x wall time from there, so the
    abort's waits and timeouts still run out; with nobody to tell, the wait raises.
    """

    def __init__(self, sitl: SitlProcess) -> None:
        self._sitl = sitl
        self._tick_s = sitl.tick_s
        self._speedup = sitl.speedup
        self.unix_epoch_s = sitl.unix_epoch_s
        self.on_sitl_exit: list[Callable[[SitlProcessError], None]] = []
        self._dead: tuple[float, float] | None = None  # (simulation time, wall time) at the child's exit

    def now(self) -> float:
        if self._dead is not None:
            sim, wall = self._dead
            return sim + (time.monotonic() - wall) * self._speedup
        return self._sitl.ticks * self._tick_s

    async def sleep(self, seconds: float) -> None:
        """About ``seconds`` of simulation time (link's timers: they need no precision)."""
        await asyncio.sleep(seconds / self._speedup)

    async def sleep_until(self, t: float) -> None:
        if self._dead is None:
            try:
                await self._sitl.wait_tick(round(t / self._tick_s))
            except SitlProcessError as exc:
                if not self.on_sitl_exit:
                    raise
                self._dead = (self._sitl.ticks * self._tick_s, time.monotonic())
                for on_exit in self.on_sitl_exit:
                    on_exit(exc)
            else:  # that tick's datagrams are in our sockets: let the transports read them (one per turn)
                for _ in range(min(self._sitl.unread(), MAX_READ_YIELDS) + 1):
                    await asyncio.sleep(0)
                return
        await asyncio.sleep(max(0.0, (t - self.now()) / self._speedup))


# --- the child ------------------------------------------------------------------------------------

def _child_main(argv: list[str]) -> int:
    """``python -m autopilot.companion.sitl_process SHM CONTROL STATUS WAKE`` (file descriptors)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the companion's: it lands the vehicles on us
    shm_fd, control_fd, status_fd, wake_fd = (int(a) for a in argv)
    ints = memoryview(mmap.mmap(shm_fd, os.fstat(shm_fd).st_size)).cast("q")
    control = Connection(control_fd, writable=False)
    status = Connection(status_fd, readable=False)
    wake = Connection(wake_fd, readable=False)
    profile = os.environ.get(PROFILE_ENV)
    try:
        specs, config = control.recv()
        if profile:
            import cProfile
            cProfile.runctx("asyncio.run(_serve(specs, config, ints, control, status, wake))", globals(), locals(),
                            profile)
        else:
            asyncio.run(_serve(specs, config, ints, control, status, wake))
    except Exception as exc:
        with contextlib.suppress(OSError):
            status.send(("error", _one_line(exc)))
        return 1
    return 0


def _one_line(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


async def _serve(specs: list[VehicleSpec], config: SitlConfig, ints: Any, control: Connection,
                 status: Connection, wake: Connection) -> None:
    server = SitlServer(specs, config)

    endpoints = [(SENT + i, v.endpoint.stats) for i, v in enumerate(server.vehicles)]

    def on_tick(n: int) -> None:
        for slot, stats in endpoints:
            ints[slot] = stats.tx_datagrams
        ints[TICKS] = n
        if n >= ints[WAKE_AT]:
            ints[WAKE_AT] = NEVER
            wake.send_bytes(b"")

    server.on_tick = on_tick
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    loop.add_signal_handler(signal.SIGTERM, stop.set)
    loop.add_reader(control.fileno(), stop.set)  # "stop", or EOF: the parent is gone
    await server.start()
    cpu0, wall0 = time.process_time(), time.monotonic()  # statistics only
    try:
        status.send(("ready", server.clock.unix_epoch_us))
        clock_task = server.clock_task
        stopping = asyncio.ensure_future(stop.wait())
        waits: list[asyncio.Future[Any]] = [stopping] if clock_task is None else [stopping, clock_task]
        await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        if clock_task is not None and clock_task.done() and not clock_task.cancelled():
            clock_task.result()  # the SITL crashed: raise it
    finally:
        loop.remove_reader(control.fileno())
        await server.stop()
    with contextlib.suppress(OSError):
        status.send(("stats", {"dropped_ticks": server.stats.dropped_ticks, "ticks": server.clock.ticks,
                               "cpu_s": time.process_time() - cpu0, "wall_s": time.monotonic() - wall0}))


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
