"""Releasing vehicles: the lost-vehicle policies and the abort.

* A lost vehicle (telemetry silent for ``lost_after_s``): its setpoints stop at once (its
  autopilot's offboard-loss failsafe takes over if the hold command does not get through).
* A lost leader puts everyone following it (directly or through another follower) on hold.
* A lost follower makes the others continue, or hold when ``mission.fly.follower_lost = "hold"``.
* When nobody is flown any more the course ends early (``outcome`` says why).
* Abort (an exception or a cancellation, e.g. Ctrl-C): every vehicle still flown is commanded to
  land (a rover: its hold), then its stream stops.

A vehicle's setpoint stream stops only after its mode switch was answered (or failed).
``Policies`` is a part of ``Companion`` (runner.py).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable

from autopilot.formation_loop import FormationLoop
from autopilot.mission import Mission
from link import CommandPolicy, LinkError, do_set_mode_params, mavlink

from .craft import Craft, Status
from .flight_phase import FlightPhase, Segment
from .options import FlyOptions

_log = logging.getLogger(__name__)

ABORT_POLICY = CommandPolicy(timeout_s=0.5, retries=3)  # mode switches on the way out: quick


class Policies:
    """Mode switches on the way out, lost vehicles, the abort (a mixin of ``Companion``)."""

    mission: Mission
    options: FlyOptions
    crafts: list[Craft]
    loop: FormationLoop
    phase: FlightPhase
    outcome: str
    _segment: Segment | None
    _course_done: asyncio.Event
    _tasks: set[asyncio.Task[None]]

    async def _switch(self, craft: Craft, mode: str | None, policy: CommandPolicy | None) -> None:
        """DO_SET_MODE to ``mode`` (None: MAV_CMD_NAV_RETURN_TO_LAUNCH); ``LinkError`` if refused or unanswered."""
        vehicle, policy = craft.link, policy or self.options.command_policy
        heartbeat = vehicle.heartbeat
        assert heartbeat is not None
        command, params = ((mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()) if mode is None else
                           (mavlink.MAV_CMD_DO_SET_MODE, do_set_mode_params(heartbeat.autopilot, heartbeat.vehicle_type,
                                                                            mode)))
        await vehicle.command_long(command, *params, timeout=policy.timeout_s, retries=policy.retries, check=True)

    async def _release(self, craft: Craft, mode: str | None, status: Status,
                       policy: CommandPolicy | None = None) -> None:
        """Switch a vehicle to ``mode`` (None: RTL) while it is still flown, falling back to its hold mode;
        then stop its setpoints (if both were refused, its autopilot's offboard-loss failsafe takes over)."""
        hold = craft.setpoints.modes.hold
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
            craft.stop_setpoints()
            if craft.status is not Status.LOST:
                craft.status = status

    def _hold(self, craft: Craft) -> None:
        if craft.status is Status.CONTROLLED:
            craft.status = Status.HOLDING
            self._spawn(self._release(craft, craft.setpoints.modes.hold, Status.HELD))

    def _lose(self, craft: Craft) -> None:
        """A vehicle whose telemetry stopped: stop its setpoints now (its autopilot's offboard-loss
        failsafe takes over if the hold command does not get through) and apply the mission policy."""
        _log.warning("%s: lost (no telemetry for %.2f s)", craft.name, craft.silence_s)
        craft.status = Status.LOST
        craft.stop_setpoints()
        self._spawn(self._release(craft, craft.setpoints.modes.hold, Status.LOST))
        held, reason = self._lost_policy(craft)
        for other in held:
            self._hold(other)
        if self.phase is not FlightPhase.LAND and not any(c.status is Status.CONTROLLED for c in self.crafts):
            self._end_course_early(reason)

    def _lost_policy(self, lost: Craft) -> tuple[list[Craft], str]:
        """Who is put on hold because ``lost`` is lost, and why the course would end."""
        followers = self._followers(lost.index)
        if followers:
            return followers, f"leader {lost.name} lost"
        if self.mission.fly.follower_lost == "hold":
            return [c for c in self.crafts if c is not lost], f"follower {lost.name} lost"
        return [], f"{lost.name} lost"

    def _end_course_early(self, reason: str) -> None:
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
        self.phase = FlightPhase.ABORT
        releases = [self._release(c, c.setpoints.modes.land, Status.LANDING, ABORT_POLICY)
                    for c in self.crafts if c.stream is not None]
        await asyncio.gather(*releases)

    def _spawn(self, coroutine: Awaitable[None]) -> None:
        task = asyncio.ensure_future(coroutine)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
