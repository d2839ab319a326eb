"""Bounded allocations and the watchdog's checks, without a flight: diverged states never size a table."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from autopilot.companion.paths import PathError, path_tables, stop_paths
from autopilot.companion.watchdog import Watchdog
from autopilot.control.formation import REF_N, REF_POS, REF_VEL
from autopilot.control.loop import M_N, M_POS, SP_N, SP_PITCH
from autopilot.formation_loop import FormationLoop
from autopilot.mission import SafetyConfig, parse_mission

pytestmark = pytest.mark.timeout(60)

MEMORY_CAP_BYTES = 1_500_000_000


def diverged_states(n: int = 3) -> np.ndarray:
    states = np.zeros((n, REF_N))
    states[-1, REF_POS] = 1e6  # 1000 km away
    states[-1, REF_VEL] = 1e4  # at 10 km/s
    return states


def test_the_stop_planner_refuses_a_diverged_state() -> None:
    with pytest.raises(PathError, match="stop path would take 1e\\+04 s"):
        stop_paths(diverged_states(), max_duration_s=30.0)
    with pytest.raises(PathError):
        stop_paths(np.full((2, REF_N), np.nan))
    ends, duration = stop_paths(np.zeros((2, REF_N)))  # at rest: the shortest stop
    assert duration == 2.0 and np.all(ends == 0.0)


def test_a_path_table_is_never_sized_by_a_diverged_duration() -> None:
    states = np.zeros((2, REF_N))
    with pytest.raises(PathError):
        path_tables(states, states, 1e12, 0.01)  # 10^14 ticks
    with pytest.raises(PathError):
        path_tables(states, states, 40.0, 0.01, max_duration_s=30.0)
    assert path_tables(states, states, 2.0, 0.01).shape == (2, 201, REF_N)


def test_the_stop_of_a_diverged_state_stays_within_a_memory_cap() -> None:
    """What OOM-killed `fly` at 100 ms / 20 %: in a child capped at 1.5 GB, it returns or refuses, quickly."""
    script = textwrap.dedent(f"""
        import resource, numpy as np
        resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_CAP_BYTES}, {MEMORY_CAP_BYTES}))
        from autopilot.companion.paths import PathError, path_tables, stop_paths
        from autopilot.control.formation import REF_N, REF_POS, REF_VEL
        states = np.zeros((3, REF_N)); states[-1, REF_POS] = 1e6; states[-1, REF_VEL] = 1e4
        try:
            ends, duration = stop_paths(states)
            path_tables(states, ends, duration, 0.01, first=0.01, max_duration_s=30.0)
            print("planned")
        except PathError as exc:
            print("refused:", exc)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=50)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("refused: the stop path would take")


MISSION = """
name = "two"
duration_s = 5.0
[trajectory]
kind = "hover"
[[vehicles]]
name = "leader"
type = "quad"
[[vehicles]]
name = "ugv"
type = "rover"
follow = "leader"
offset_m = [-2.0, 0.0, 0.0]
"""


def watchdog(**safety) -> tuple[Watchdog, FormationLoop]:
    import dataclasses

    mission = dataclasses.replace(parse_mission(MISSION, "<two>"), safety=SafetyConfig(**safety))
    loop = FormationLoop.from_mission(mission, gains=mission.resolve_gains("fly", "tuned"), rate_hz=100.0)
    return Watchdog(mission, loop), loop


def rows(position=(0.0, 0.0, -5.0), pitch: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    meas, ref, sp = np.zeros(M_N), np.zeros(REF_N), np.zeros(SP_N)
    meas[M_POS:M_POS + 3] = position
    ref[REF_POS + 2] = -5.0
    sp[SP_PITCH] = pitch
    return meas, ref, sp


def test_the_watchdog_tracking_error_and_the_rover_altitude() -> None:
    dog, _ = watchdog(max_tracking_error_m=5.0)
    assert dog.check(0.0, 0, *rows((4.9, 0.0, -5.0))) is None
    assert dog.check(0.0, 0, *rows((5.1, 0.0, -5.0))) == "tracking error 5.10 m > 5 m"
    assert dog.check(0.0, 1, *rows((0.0, 0.0, 0.0))) is None  # a rover on the ground: no altitude reference
    assert dog.check(0.0, 0, *rows((np.nan, 0.0, -5.0))).startswith("tracking error nan")


def test_the_watchdog_tilt_saturation_needs_a_continuous_stretch() -> None:
    dog, _ = watchdog(max_tilt_saturation_s=3.0)
    at_limit = dog.tilt_limit  # [limits] tilt_max
    assert at_limit > 0.0
    for k in range(301):  # 3.0 s at the limit: not yet
        assert dog.check(k * 0.01, 0, *rows(pitch=at_limit)) is None
    assert dog.check(3.02, 0, *rows(pitch=0.5 * at_limit)) is None  # a break resets it
    assert dog.check(3.03, 0, *rows(pitch=at_limit)) is None
    assert dog.check(6.04, 0, *rows(pitch=at_limit)).startswith("tilt at its limit")


def test_the_watchdog_geofence_radius_and_ceiling() -> None:
    dog, _ = watchdog(geofence_radius_m=20.0, max_altitude_m=30.0, max_tracking_error_m=1e3)
    assert dog.check(0.0, 0, *rows((19.0, 0.0, -5.0))) is None
    assert "geofence radius 20 m" in dog.check(0.0, 0, *rows((21.0, 0.0, -5.0)))
    assert "ceiling 30 m" in dog.check(0.0, 0, *rows((0.0, 0.0, -31.0)))
