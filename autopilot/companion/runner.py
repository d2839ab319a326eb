"""The companion: one asyncio process flies every vehicle of a mission through its phases.

Two tasks run side by side.  The **ticker** runs at the loop rate on absolute deadlines of the
injected clock for the whole flight: each tick turns the latest telemetry into measured states,
predicts them over their measurement age (delay compensation), watches for lost vehicles, steps
the current *segment* (a ``FormationLoop`` and its tick counter) and sends the setpoints of every
vehicle it flies.  Segments chain inside the ticker (approach -> mission -> stop), so the mission
starts exactly one period after the approach's last tick.  The **script** moves through the
phases:

connect -> healthy -> stream (hold setpoints) -> arm -> offboard -> approach (per-vehicle quintics
to the start slots) -> mission (the FormationLoop; followers on their leader's telemetry) -> stop
(quintics to rest) -> land or RTL -> disarm.

Policies: a lost leader puts its followers on hold; a lost follower makes the others continue or
hold (``mission.fly.follower_lost``); an exception or a cancellation (Ctrl-C) commands every
vehicle still flown to land (rovers: hold).  A vehicle's setpoint stream stops only after its mode
switch was answered (or failed); a vehicle that stopped answering gets its stream stopped at once
so that its autopilot's offboard-loss failsafe takes over.  ``Companion.fly`` runs it all.
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import gc
import logging
import math
import time
from collections.abc import Awaitable, Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from autopilot.control.formation import REF_POS
from autopilot.control.loop import (
    M_N, M_POS, SP_PITCH, SP_ROLL, SP_ROVER_SPEED, SP_ROVER_YAW_RATE, SP_THRUST, SP_YAW, predict_measurements,
)
from autopilot.control.rotation import euler_to_quaternion
from autopilot.formation_loop import FormationLoop
from autopilot.metrics import VehicleTrace
from autopilot.mission import Mission, start_positions
from link import (
    AttitudeStream, CommandPolicy, Connection, LandedState, LinkError, SetpointStream, UnsupportedVehicle, Vehicle,
    VelocityFrame, VelocityStream, do_set_mode_params, mavlink, wait_vehicle,
)

from .clock import Clock
from .clock_sync import ClockOffset
from .errors import FlightError
from .flight_modes import FlightModes, check_thrust_semantics, flight_modes
from .measurement import MeasuredState, align_origins
from .paths import (
    PathError, approach_plan, check_separation, own_path_loop, path_tables, raise_references, rest_state, stop_paths,
)
from .recorder import Disturbance, FlightRecorder

_log = logging.getLogger(__name__)

TIMESYNC_HZ = 2.0
ARMED_REPORT_S = 3.0  # after its ARM was accepted, a vehicle's HEARTBEAT reports it armed within this
GCS_HEARTBEAT_HZ = 1.0
GCS_HEARTBEAT = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                  mavlink.MAV_STATE_ACTIVE, 3)
FRESH_S = 0.5  # telemetry younger than this is fresh (healthy phase)
ABORT_POLICY = CommandPolicy(timeout_s=0.5, retries=3)  # mode switches on the way out: quick
GC_YOUNG = 0  # generation collected after every tick
GC_MIDDLE, GC_MIDDLE_EVERY = 1, 100  # and the next one every this many ticks (the oldest: after the flight)
STOPPED_STREAMS = ("ATTITUDE_QUATERNION", "ODOMETRY", "GLOBAL_POSITION_INT")  # the loop reads neither


@contextlib.contextmanager
def _garbage_collected_between_ticks() -> Iterator[None]:
    """No automatic garbage collection during the flight (a collection of the young generations takes
    up to ~1.5 ms, of everything tens of ms): the ticker collects the young ones right after each tick
    instead, the oldest is left to after the flight.  Everything alive at the start is frozen out."""
    was_enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


class Phase(Enum):
    CONNECT = "connect"
    HEALTHY = "healthy"
    STREAM = "stream"
    ARM = "arm"
    OFFBOARD = "offboard"
    APPROACH = "approach"
    MISSION = "mission"
    STOP = "stop"
    LAND = "land"
    DONE = "done"
    ABORT = "abort"


AIRBORNE_PHASES = frozenset({Phase.APPROACH, Phase.MISSION, Phase.STOP})


class Status(Enum):
    WAITING = "waiting"
    READY = "ready"
    CONTROLLED = "controlled"  # the companion computes and sends its setpoints
    HOLDING = "holding"  # hold commanded, still flown until the vehicle answers
    HELD = "held"
    LOST = "lost"
    LANDING = "landing"
    DONE = "done"


@dataclass(frozen=True)
class Target:
    """Where to find one mission vehicle: its connection and, when it shares one, its system id."""

    name: str
    connection: Connection
    system_id: int | None = None


@dataclass(frozen=True)
class FlyOptions:
    controller: str | None = None  # default: the mission's
    gains: str | None = None  # default: the mission's [fly].gains, else its [controller].gains
    rate_hz: float = 100.0
    delay_compensation: bool = True
    lost_after_s: float = 0.5  # telemetry silence after which a vehicle is lost
    connect_timeout_s: float = 30.0
    healthy_timeout_s: float = 30.0
    stream_lead_s: float = 1.5  # setpoints stream this long before OFFBOARD is requested (PX4: >= 1 s)
    land_timeout_s: float = 240.0
    disarm_after_s: float = 5.0  # landed this long and still armed: disarm explicitly
    command_policy: CommandPolicy = CommandPolicy()


@dataclass
class Craft:
    """One mission vehicle under the companion."""

    index: int
    name: str
    is_quad: bool
    target: Target
    state: MeasuredState
    vehicle: Vehicle | None = None
    clock_offset: ClockOffset | None = None
    modes: FlightModes | None = None
    stream: SetpointStream | None = None
    status: Status = Status.WAITING
    measurement_age_s: float = 0.0  # of the position sample the loop used
    silence_s: float = 0.0  # since the last position sample arrived

    @property
    def link(self) -> Vehicle:
        assert self.vehicle is not None, f"{self.name} is not connected"
        return self.vehicle


@dataclass
class Segment:
    """A loop the ticker steps for ``n_ticks`` ticks (None: holds tick 0), then ``then()`` (if any)."""

    phase: Phase
    loop: FormationLoop
    n_ticks: int | None = None
    then: Callable[[], Segment] | None = None
    on_start: Callable[[float, np.ndarray], None] | None = None  # (nominal time, measured states) of tick 0
    record: bool = False
    k0: int = 0  # global tick of its tick 0, set when it starts


@dataclass
class LoopTiming:
    """Per tick: lateness of its start after the deadline and period (companion clock, s); compute time
    of the control step and of the whole tick (wall, s)."""

    lateness: list[float] = field(default_factory=list)
    period: list[float] = field(default_factory=list)
    step: list[float] = field(default_factory=list)
    tick: list[float] = field(default_factory=list)
    skipped: int = 0  # deadlines missed by more than a period (not run)


@dataclass
class FlightResult:
    mission: Mission
    controller: str
    gains: str
    rate_hz: float
    delay_compensation: bool
    outcome: str  # "completed", or why the mission ended early
    altitude_shift_m: float
    traces: list[VehicleTrace]
    timing: LoopTiming
    mission_wall_s: float
    link: dict[str, dict]

    @property
    def realtime_factor(self) -> float:
        """Mission seconds flown per wall second (0 before the mission)."""
        flown = float(self.traces[0].t[-1]) if self.traces else 0.0
        return flown / self.mission_wall_s if self.mission_wall_s > 0 else 0.0


MissionHook = Callable[["Companion"], Awaitable[None]]


class Companion:
    """Flies ``mission`` with the vehicles at ``targets`` (one per mission vehicle) on ``clock``.

    ``origins``: each vehicle's local-frame origin in the mission frame, when known (the bundled
    SITL); otherwise they are aligned from HOME_POSITION, the first vehicle being at its mission
    start.  ``rover_point_reported``: rovers report their controlled point (the bundled SITL), not
    their axle.  ``on_mission_start`` runs as a task from mission t = 0; ``disturbance`` (the true
    one, when known) goes to the plots.
    """

    def __init__(self, mission: Mission, targets: Iterable[Target], clock: Clock, options: FlyOptions = FlyOptions(),
                 *, origins: Mapping[str, tuple[float, float, float]] | None = None, rover_point_reported: bool = False,
                 on_mission_start: MissionHook | None = None, disturbance: Disturbance | None = None) -> None:
        self.mission = mission
        self.clock = clock
        self.options = options
        self.loop = FormationLoop.from_mission(mission, controller=options.controller,
                                               gains=options.gains or mission.fly.gains, rate_hz=options.rate_hz)
        self.altitude_shift_m = raise_references(self.loop, mission)
        by_name = {t.name: t for t in targets}
        missing = [v.name for v in mission.vehicles if v.name not in by_name]
        if missing:
            raise ValueError(f"no target for {', '.join(missing)}")
        point_offset = 0.0 if rover_point_reported else mission.ugv.point_offset
        self.crafts = [
            Craft(i, v.name, v.type == "quad", by_name[v.name],
                  MeasuredState(v.type == "rover", (origins or {}).get(v.name, (0.0, 0.0, 0.0)), point_offset))
            for i, v in enumerate(self.loop.vehicles)
        ]
        self._origins_known = origins is not None
        self._on_mission_start = on_mission_start
        self._disturbance = disturbance
        n = len(self.crafts)
        self.meas = np.zeros((n, M_N))
        self._predicted = np.zeros((n, M_N))
        self.phase = Phase.CONNECT
        self.outcome = "completed"
        self.timing = LoopTiming()
        self.recorder = FlightRecorder(self.loop, clock.now)
        self._segment: Segment | None = None
        self._course_done = asyncio.Event()  # the last chained segment ran its last tick
        self._k = -1  # last global tick run
        self._tick_waiter: asyncio.Future[None] | None = None
        self._stopped = False
        self._failure: asyncio.Future[None] | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._mission_wall: list[float] = []  # perf_counter at mission start and end

    # --- state for the live view and tests ---------------------------------------------------------

    @property
    def dt(self) -> float:
        return self.loop.dt

    @property
    def mission_time(self) -> float | None:
        """Seconds into the mission (None before it)."""
        segment = self._segment
        if segment is None or self.phase is not Phase.MISSION:
            return None
        return max(0, self._k - segment.k0) * self.dt

    def position_error(self, craft: Craft) -> float:
        """Horizontal distance of the measured position from its current reference, m."""
        d = self.meas[craft.index, M_POS:M_POS + 2] - self.loop.cur_ref[craft.index, REF_POS:REF_POS + 2]
        return math.hypot(float(d[0]), float(d[1]))

    def craft(self, name: str) -> Craft:
        return next(c for c in self.crafts if c.name == name)

    async def next_tick(self) -> None:
        """Return after the next loop tick (``FlightError`` once the companion has stopped)."""
        if self._stopped:
            raise FlightError("the companion has stopped")
        if self._tick_waiter is None or self._tick_waiter.done():
            self._tick_waiter = asyncio.get_running_loop().create_future()
        await asyncio.shield(self._tick_waiter)

    async def wait_until(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Tick by tick until ``condition()``; ``FlightError`` after ``timeout_s`` of companion time."""
        deadline = self.clock.now() + timeout_s
        while not condition():
            if self.clock.now() > deadline:
                raise FlightError(f"timed out after {timeout_s:g} s waiting for {what}")
            await self.next_tick()

    async def wait_for(self, seconds: float) -> None:
        """``seconds`` of companion time."""
        deadline = self.clock.now() + seconds
        while self.clock.now() < deadline:
            await self.next_tick()

    # --- the flight ------------------------------------------------------------------------------

    async def fly(self) -> FlightResult:
        """Fly the mission end to end; on an exception or a cancellation, land everything first."""
        await self._run(self._script())
        return self.result()

    async def hold_on_ground(self, seconds: float) -> LoopTiming:
        """Connect, become healthy and stream hold setpoints for ``seconds`` without arming: the loop's
        whole work while nothing flies (`formation bench loop`); the timing of those ticks."""

        async def script() -> None:
            await self._each(self._connect)
            await self._become_healthy()
            self._stream_hold()
            self.timing = LoopTiming()
            await self.wait_for(seconds)
            for craft in self.crafts:
                if craft.stream is not None:
                    craft.stream.stop()
                    craft.stream = None

        await self._run(script())
        return self.timing

    async def _run(self, script_coroutine: Awaitable[None]) -> None:
        """The ticker and ``script_coroutine`` side by side; on any failure or cancellation, abort."""
        loop = asyncio.get_running_loop()
        self._failure = loop.create_future()
        self._warm_up()
        ticker = loop.create_task(self._run_ticker(), name="companion ticker")
        script = asyncio.ensure_future(script_coroutine)
        try:
            await asyncio.wait({script, self._failure}, return_when=asyncio.FIRST_COMPLETED)
            if not script.done():
                self._failure.result()  # the ticker failed: raise its error
            script.result()
        except BaseException as error:
            script.cancel()
            await asyncio.gather(script, return_exceptions=True)
            _log.warning("aborting the flight: %r", error)
            await self._abort()
            raise
        finally:
            for task in (*self._tasks, ticker):
                task.cancel()
            await asyncio.gather(*self._tasks, ticker, return_exceptions=True)
            self._stopped = True
            if self._tick_waiter is not None and not self._tick_waiter.done():
                self._tick_waiter.set_exception(FlightError("the companion has stopped"))
            self.recorder.stop()
            for craft in self.crafts:
                if craft.clock_offset is not None:
                    craft.clock_offset.close()
                if craft.vehicle is not None:
                    craft.vehicle.close()  # its watchdog, TIMESYNC and streams (the connection stays open)

    async def _script(self) -> None:
        await self._each(self._connect)
        self.phase = Phase.HEALTHY
        await self._become_healthy()
        self.phase = Phase.STREAM
        approach = self._stream_hold()
        await self.wait_for(self.options.stream_lead_s)
        self.phase = Phase.ARM
        await self._each(self._arm)
        self.phase = Phase.OFFBOARD
        await self._each(self._engage)
        self._start_segment(approach)
        await self._course_done.wait()
        await self.wait_until(lambda: all(c.status is not Status.HOLDING for c in self.crafts),
                              self.options.healthy_timeout_s, "the vehicles put on hold to answer")
        self.phase = Phase.LAND
        await self._each(self._finish, [c for c in self.crafts if c.status in (Status.CONTROLLED, Status.HELD)])
        self.phase = Phase.DONE

    async def _each(self, action: Callable[[Craft], Awaitable[None]], crafts: Iterable[Craft] | None = None) -> None:
        await asyncio.gather(*(action(c) for c in (self.crafts if crafts is None else crafts)))

    # --- phases ----------------------------------------------------------------------------------

    async def _connect(self, craft: Craft) -> None:
        target, options = craft.target, self.options
        try:
            vehicle = await wait_vehicle(target.connection, timeout=options.connect_timeout_s,
                                         system_id=target.system_id, clock=self.clock.now,
                                         link_timeout_s=options.lost_after_s, command_policy=options.command_policy)
        except LinkError:
            which = f" from system {target.system_id}" if target.system_id is not None else ""
            raise FlightError(f"{craft.name}: no autopilot HEARTBEAT{which} on {target.connection.url} "
                              f"within {options.connect_timeout_s:g} s") from None
        vehicle.name = craft.name
        craft.clock_offset = ClockOffset(vehicle, self.clock.now)
        vehicle.start_timesync(TIMESYNC_HZ)
        craft.vehicle = vehicle

    async def _become_healthy(self) -> None:
        await self._each(self._configure)

        def unhealthy() -> list[str]:
            return [f"{c.name} ({reason})" for c in self.crafts if (reason := self._unhealthy(c))]

        timeout = self.options.healthy_timeout_s
        try:
            await self.wait_until(lambda: not unhealthy(), timeout, "healthy vehicles")
        except FlightError:
            raise FlightError(f"not healthy after {timeout:g} s: {', '.join(unhealthy())}") from None
        if not self._origins_known:
            self._align_origins()
        await self.next_tick()  # measured states from this telemetry (in the aligned frame)
        for craft in self.crafts:
            craft.status = Status.READY

    async def _configure(self, craft: Craft) -> None:
        """Flight modes from the HEARTBEAT; position and attitude at the loop rate."""
        vehicle = craft.link
        assert vehicle.heartbeat is not None
        try:
            craft.modes = flight_modes(vehicle.heartbeat, craft.is_quad)
            await check_thrust_semantics(craft.name, vehicle, craft.is_quad)
            for name in ("LOCAL_POSITION_NED", "ATTITUDE"):
                await vehicle.set_message_interval(name, self.options.rate_hz)
            for name in STOPPED_STREAMS:
                await vehicle.set_message_interval(name, 0.0, check=False)
            if not self._origins_known:
                await vehicle.request_message("HOME_POSITION", check=False)
        except (UnsupportedVehicle, LinkError) as exc:
            raise FlightError(f"{craft.name}: {exc}") from None

    def _unhealthy(self, craft: Craft) -> str | None:
        """Why a vehicle is not ready to arm yet (None: it is)."""
        vehicle, now = craft.link, self.clock.now()
        position, attitude, status = vehicle.position_ned, vehicle.attitude, vehicle.sys_status
        if position is None or now - position.received_at > FRESH_S:
            return "no fresh LOCAL_POSITION_NED"
        if attitude is None or now - attitude.received_at > FRESH_S:
            return "no fresh ATTITUDE"
        if not self._origins_known and vehicle.home is None:
            return "no HOME_POSITION"
        if self.options.delay_compensation and (craft.clock_offset is None or craft.clock_offset.offset_s is None):
            return "no TIMESYNC answer"
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        if status is not None and status.sensors_present & prearm and not status.sensors_health & prearm:
            return "pre-arm checks failing"
        if vehicle.armed:
            return "already armed"
        return None

    def _align_origins(self) -> None:
        """Local origins in the mission frame from HOME_POSITION; the first vehicle is at its start."""
        anchor = self.crafts[0]
        position = anchor.link.position_ned
        assert position is not None
        start = np.asarray(start_positions(self.mission)[anchor.name][0])
        homes = {c.name: c.link.home for c in self.crafts}
        origins = align_origins(homes, anchor.name, start - np.asarray(position.position))
        for craft in self.crafts:
            craft.state.origin = origins[craft.name]

    def _stream_hold(self) -> Segment:
        """Start every setpoint stream, holding each vehicle where it is; returns the approach segment."""
        starts = np.stack([rest_state(row) for row in self.meas])
        tables, _ = approach_plan(self.loop, starts, self.mission.fly.approach_speed_mps)
        try:
            check_separation(tables, [c.name for c in self.crafts], self.dt)
        except PathError as exc:
            raise FlightError(str(exc)) from None
        approach = own_path_loop(self.loop, tables)
        self._start_segment(Segment(Phase.STREAM, approach))
        for craft in self.crafts:
            vehicle = craft.link
            craft.stream = (vehicle.stream_attitude(self.options.rate_hz) if craft.is_quad
                            else vehicle.stream_velocity(self.options.rate_hz, VelocityFrame.BODY_NED))
            craft.status = Status.CONTROLLED
        return Segment(Phase.APPROACH, approach, tables.shape[1] - 1, then=self._mission_segment)

    async def _arm(self, craft: Craft) -> None:
        try:
            await craft.link.arm()
        except LinkError as exc:
            raise FlightError(f"{craft.name}: arming failed: {exc}") from None

    async def _engage(self, craft: Craft) -> None:
        assert craft.modes is not None
        await self.wait_until(lambda: craft.link.armed is True, ARMED_REPORT_S, f"{craft.name} to report armed")
        try:
            await craft.link.set_mode(craft.modes.offboard)
        except LinkError as exc:
            raise FlightError(f"{craft.name}: {craft.modes.offboard} refused: {exc}") from None

    def _start_segment(self, segment: Segment) -> None:
        """Step ``segment`` from the next tick on."""
        segment.k0 = self._k + 1
        self._segment = segment
        self.phase = segment.phase

    def _mission_segment(self) -> Segment:
        return Segment(Phase.MISSION, self.loop, int(round(self.mission.duration_s / self.dt)) + 1,
                       then=self._stop_segment, on_start=self._start_mission, record=True)

    def _start_mission(self, t: float, meas: np.ndarray) -> None:
        """Mission t = 0 at companion time ``t`` (inside the tick): governors from the measured offsets."""
        self.loop.start(meas)
        self.loop.variation[:] = 0.0
        self.recorder.start(t, [c.link for c in self.crafts], [c.state for c in self.crafts])
        self._mission_wall = [time.perf_counter()]
        if self._on_mission_start is not None:
            self._spawn(self._on_mission_start(self))

    def _stop_segment(self) -> Segment:
        """From the mission's last reference states to rest (starting one period on)."""
        self._mission_wall.append(time.perf_counter())
        states = self.loop.cur_ref.copy()
        ends, duration = stop_paths(states)
        tables = path_tables(states, ends, duration, self.dt, first=self.dt)
        return Segment(Phase.STOP, own_path_loop(self.loop, tables), tables.shape[1])

    async def _finish(self, craft: Craft) -> None:
        """Land (or RTL) a quad and see it disarm; a rover holds and is disarmed."""
        vehicle, options = craft.link, self.options
        modes = craft.modes
        assert modes is not None
        rtl = craft.is_quad and self.mission.fly.finish == "rtl"
        await self._release(craft, None if rtl else modes.land, Status.LANDING)
        if craft.is_quad:
            await self.wait_until(lambda: vehicle.landed_state is LandedState.ON_GROUND, options.land_timeout_s,
                                  f"{craft.name} to land")
            with contextlib.suppress(FlightError):  # auto-disarm, as PX4 and ArduPilot do after landing
                await self.wait_until(lambda: vehicle.armed is False, options.disarm_after_s, f"{craft.name} to disarm")
        if vehicle.armed:
            try:
                await vehicle.disarm()
            except LinkError as exc:
                raise FlightError(f"{craft.name}: disarming failed: {exc}") from None
        craft.status = Status.DONE

    # --- releasing vehicles: policies and abort --------------------------------------------------

    async def _switch(self, craft: Craft, mode: str | None, policy: CommandPolicy | None) -> None:
        """DO_SET_MODE to ``mode`` (None: MAV_CMD_NAV_RETURN_TO_LAUNCH); ``LinkError`` if refused or unanswered."""
        vehicle, policy = craft.link, policy or self.options.command_policy
        heartbeat = vehicle.heartbeat
        assert heartbeat is not None
        command, params = ((mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()) if mode is None else
                           (mavlink.MAV_CMD_DO_SET_MODE, do_set_mode_params(heartbeat.autopilot, heartbeat.vehicle_type,
                                                                            mode)))
        await vehicle.command_long(command, *params, timeout=policy.timeout_s, retries=policy.retries, check=True)

    async def _release(self, craft: Craft, mode: str | None, status: Status, policy: CommandPolicy | None = None) -> None:
        """Switch a vehicle to ``mode`` (None: RTL) while it is still flown, falling back to its hold mode;
        then stop its setpoints (if both were refused, its autopilot's offboard-loss failsafe takes over)."""
        assert craft.modes is not None
        hold = craft.modes.hold
        try:
            try:
                await self._switch(craft, mode, policy)
            except LinkError as exc:
                if mode == hold:
                    raise
                _log.warning("%s: %s: %s; holding instead", craft.name, mode or "RTL", exc)
                await self._switch(craft, hold, policy)
        except LinkError as exc:
            _log.warning("%s: no mode switch (%s); its offboard-loss failsafe takes over", craft.name, exc)
        finally:
            if craft.stream is not None:
                craft.stream.stop()
                craft.stream = None
            if craft.status is not Status.LOST:
                craft.status = status

    def _hold(self, craft: Craft) -> None:
        if craft.status is Status.CONTROLLED:
            assert craft.modes is not None
            craft.status = Status.HOLDING
            self._spawn(self._release(craft, craft.modes.hold, Status.HELD))

    def _lose(self, craft: Craft) -> None:
        """A vehicle whose telemetry stopped: stop its setpoints now (its autopilot's offboard-loss
        failsafe takes over if the hold command does not get through) and apply the mission policy."""
        _log.warning("%s: lost (no telemetry for %.2f s)", craft.name, craft.silence_s)
        craft.status = Status.LOST
        if craft.stream is not None:
            craft.stream.stop()
            craft.stream = None
        assert craft.modes is not None
        self._spawn(self._release(craft, craft.modes.hold, Status.LOST))
        followers = self._followers(craft.index)
        if followers:
            reason = f"leader {craft.name} lost"
        elif self.mission.fly.follower_lost == "hold":
            followers, reason = [c for c in self.crafts if c is not craft], f"follower {craft.name} lost"
        else:
            reason = f"{craft.name} lost"
        for other in followers:
            self._hold(other)
        if self.phase is not Phase.LAND and not any(c.status is Status.CONTROLLED for c in self.crafts):
            self.outcome = f"ended early: {reason}"
            if self._segment is not None:
                self._segment.record = False
            self._course_done.set()

    def _followers(self, index: int) -> list[Craft]:
        """Everyone following vehicle ``index``, directly or through another follower."""
        found: list[Craft] = []
        frontier = {index}
        while frontier:
            frontier = {i for i in range(len(self.crafts)) if int(self.loop.leader[i]) in frontier}
            found += [self.crafts[i] for i in sorted(frontier)]
        return found

    async def _abort(self) -> None:
        """Every vehicle still flown is commanded to land (a rover: its hold); then its stream stops."""
        self.phase = Phase.ABORT
        releases = []
        for craft in self.crafts:
            if craft.stream is not None:
                assert craft.modes is not None
                releases.append(self._release(craft, craft.modes.land, Status.LANDING, ABORT_POLICY))
        await asyncio.gather(*releases)

    def _spawn(self, coroutine: Awaitable[None]) -> None:
        task = asyncio.ensure_future(coroutine)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    # --- the ticker ------------------------------------------------------------------------------

    def _warm_up(self) -> None:
        """Compile (or load from the cache) the jitted loop before the first deadline."""
        probe = np.zeros((1, M_N))
        predict_measurements(probe, np.zeros((1, 3)), 0.0, probe.copy())
        loop = copy.deepcopy(self.loop)
        loop.start(np.zeros_like(self.meas))
        loop.step(0, np.zeros_like(self.meas))

    async def _run_ticker(self) -> None:
        with _garbage_collected_between_ticks():
            await self._tick_forever()

    async def _tick_forever(self) -> None:
        clock, dt = self.clock, self.dt
        heartbeat_every = max(1, round(1.0 / (GCS_HEARTBEAT_HZ * dt)))
        t0 = clock.now()
        k, previous = 0, math.nan
        while True:
            deadline = t0 + k * dt
            await clock.sleep_until(deadline)
            started, wall = clock.now(), time.perf_counter()
            timing = self.timing
            timing.lateness.append(started - deadline)
            if k:
                timing.period.append(started - previous)
            previous = started
            self._k = k
            if self._failure is not None and not self._failure.done():
                try:
                    self._tick(deadline)
                except Exception as exc:  # the loop is broken: stop computing, abort the flight
                    self._segment = None
                    self._failure.set_exception(exc)
            timing.tick.append(time.perf_counter() - wall)
            if k % heartbeat_every == 0:
                self._send_heartbeats()
            if self._tick_waiter is not None and not self._tick_waiter.done():
                self._tick_waiter.set_result(None)
            gc.collect(GC_MIDDLE if k % GC_MIDDLE_EVERY == 0 else GC_YOUNG)  # in the slack after the tick
            k += 1
            behind = math.floor((clock.now() - t0) / dt) - k
            if behind > 0:  # more than a period late: skip the missed deadlines, never burst
                timing.skipped += behind
                k += behind

    def _send_heartbeats(self) -> None:
        """The companion's HEARTBEAT on every connection, on the companion clock (PX4's data-link-loss
        failsafe counts them in the vehicle's time, which in lockstep is not wall time)."""
        for connection in {id(c.target.connection): c.target.connection for c in self.crafts}.values():
            if not connection.closed:
                connection.send(GCS_HEARTBEAT)

    def _tick(self, t: float) -> None:
        """Loop tick of nominal time ``t`` (its deadline: a late tick still predicts to it)."""
        self._measure(t)
        segment = self._segment
        if segment is None:
            return
        local = 0 if segment.n_ticks is None else self._k - segment.k0
        if segment.n_ticks is not None and local >= segment.n_ticks:
            if segment.then is None:
                local = segment.n_ticks - 1  # hold its last row
            else:
                segment = self._segment = segment.then()
                segment.k0, local = self._k, 0
                if self.phase not in (Phase.LAND, Phase.ABORT, Phase.DONE):
                    self.phase = segment.phase
        meas = self._predict() if self.options.delay_compensation else self.meas
        if local == 0 and segment.on_start is not None:
            segment.on_start(t, meas)
        started = time.perf_counter()
        sp = segment.loop.step(local, meas)
        self.timing.step.append(time.perf_counter() - started)
        for c in self.crafts:
            if c.stream is not None:
                self._send(c, sp[c.index])
        if segment.record:
            self.recorder.record_tick(local * self.dt)
        if segment.then is None and segment.n_ticks is not None and local == segment.n_ticks - 1:
            self._course_done.set()

    def _measure(self, t: float) -> None:
        """Latest telemetry into ``meas`` with its age at ``t``; a vehicle silent for ``lost_after_s`` is lost."""
        for c in self.crafts:
            vehicle = c.vehicle
            position = vehicle.position_ned if vehicle is not None else None
            attitude = vehicle.attitude if vehicle is not None else None
            if vehicle is None or position is None or attitude is None:
                continue
            c.state.fill(position, attitude, self.meas[c.index])
            assert c.clock_offset is not None
            c.measurement_age_s = max(0.0, t - c.clock_offset.measured_at(position))
            c.silence_s = t - position.received_at
            if c.silence_s > self.options.lost_after_s and c.status in (Status.CONTROLLED, Status.HOLDING):
                self._lose(c)
            elif c.status is Status.CONTROLLED and self.phase in AIRBORNE_PHASES and vehicle.armed is False:
                raise FlightError(f"{c.name} disarmed while flown")

    def _predict(self) -> np.ndarray:
        """Each vehicle's measured state carried over its measurement age with the commanded accelerations."""
        acc = self.loop.cmd_acc
        for c in self.crafts:
            i = c.index
            predict_measurements(self.meas[i:i + 1], acc[i:i + 1], c.measurement_age_s, self._predicted[i:i + 1])
        return self._predicted

    @staticmethod
    def _send(craft: Craft, sp: np.ndarray) -> None:
        stream = craft.stream
        if isinstance(stream, AttitudeStream):
            q = euler_to_quaternion(float(sp[SP_ROLL]), float(sp[SP_PITCH]), float(sp[SP_YAW]))
            stream.update(q, min(max(float(sp[SP_THRUST]), 0.0), 1.0))
        elif isinstance(stream, VelocityStream):
            stream.update((float(sp[SP_ROVER_SPEED]), 0.0, 0.0), yaw_rate=float(sp[SP_ROVER_YAW_RATE]))
        else:
            return
        stream.send_now()

    # --- result ----------------------------------------------------------------------------------

    def result(self) -> FlightResult:
        """What was flown so far (traces from mission t = 0)."""
        offsets = [c.clock_offset.offset_s if c.clock_offset is not None else None for c in self.crafts]
        traces = self.recorder.traces(offsets, self._disturbance) if self.recorder.ticks else []
        wall = self._mission_wall
        mission_wall = (wall[1] if len(wall) > 1 else time.perf_counter()) - wall[0] if wall else 0.0
        link = {}
        for c in self.crafts:
            v, stats = c.link, c.link.stats
            delay = c.clock_offset.delay_s if c.clock_offset is not None else None
            link[c.name] = {
                "status": c.status.value,
                "telemetry_age_ms": None if delay is None else delay * 1e3,
                "round_trip_ms": None if v.round_trip_s is None else v.round_trip_s * 1e3,
                "loss_ratio": stats.loss_ratio,
                "link_losses": stats.link_losses,
                "rx_messages": stats.rx_messages,
            }
        return FlightResult(
            mission=self.mission, controller=self.loop.controller, gains=self.loop.gains, rate_hz=1.0 / self.dt,
            delay_compensation=self.options.delay_compensation, outcome=self.outcome,
            altitude_shift_m=self.altitude_shift_m, traces=traces, timing=self.timing, mission_wall_s=mission_wall,
            link=link,
        )
