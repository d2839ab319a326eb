"""Physical parameters and sizes of a mission are bounded: one line naming the file and key, exit 2.

Each case is one that crashed or hung `simulate` or `mission check` before the bounds
(autopilot/mission_limits.py, field metadata of autopilot/control/params.py and sitl/config.py).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from autopilot import mission_limits
from autopilot.cli import main
from autopilot.mission import load_mission

PAPER = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral.toml"
BASE = PAPER.read_text()  # has [trajectory], [formation], [limits], [report]: the cases below use MINI for those
MINI = 'name = "mini"\nduration_s = 5.0\n[[vehicles]]\nname = "lead"\ntype = "quad"\n'


def _chain(n: int) -> str:
    text = 'name = "chain"\nduration_s = 1.0\n[[vehicles]]\nname = "v0"\ntype = "quad"\n'
    return text + "".join(f'[[vehicles]]\nname = "v{i}"\ntype = "quad"\nfollow = "v{i - 1}"\n'
                          f"offset_m = [-1.5, 0.0, 0.0]\n" for i in range(1, n))


CASES = {
    "mass 0": (BASE + "[airframe]\nmass = 0.0\n", "airframe.mass: expected a value > 0"),
    "negative mass": (BASE + "[airframe]\nmass = -1.0\n", "airframe.mass: expected a value > 0"),
    "negative gravity": (BASE + "[airframe]\ngravity = -9.81\n", "airframe.gravity: expected a value > 0"),
    "zero inertia": (BASE + "[airframe]\ninertia_z = 0.0\n", "airframe.inertia_z: expected a value > 0"),
    "zero arm": (BASE + "[airframe]\narm_length = 0.0\n", "airframe.arm_length: expected a value > 0"),
    "zero rotor constant": (BASE + "[airframe]\nrotor_thrust_coefficient = 0.0\n",
                            "airframe.rotor_thrust_coefficient: expected a value > 0"),
    "zero yaw moment": (BASE + "[airframe]\nyaw_moment_per_thrust = 0.0\n", "airframe.yaw_moment_per_thrust"),
    "thrust-to-weight 0": (BASE + "[airframe]\nthrust_to_weight = 0.0\n",
                           "airframe.thrust_to_weight: expected a value >= 1.2"),
    "usable thrust too low": (MINI + "[limits]\nthrust_max_normalized = 0.5\n",
                              "airframe.thrust_to_weight: 2 x limits.thrust_max_normalized 0.5 = 1"),
    "thrust min above hover": (MINI + "[limits]\nthrust_min_normalized = 0.6\n", "limits.thrust_min_normalized"),
    "tilt 90 deg": (MINI + "[limits]\ntilt_max = 1.5708\n", "limits: tilt_max must be in (0, pi/2)"),
    "ugv point offset 0": (BASE + "[ugv]\npoint_offset = 0.0\n", "ugv.point_offset: expected a value > 0"),
    "ugv theta1 0": (BASE + "[ugv]\ntheta = [0.0, 0.2424, -0.00093603, 0.99629, -0.0037256, 1.0915]\n",
                     "ugv.theta[0]: expected a value > 0"),
    "formation tau 0": (MINI + "[formation]\ntau = [0.0, 1.5, 0.5]\n", "formation.tau: expected a value > 0"),
    "duration 1e7": (BASE.replace("duration_s = 60.0", "duration_s = 1e7"), "duration_s: expected a value <= 1800"),
    "duration 1e308": (BASE.replace("duration_s = 60.0", "duration_s = 1e308"), "duration_s: expected a number of "
                       "magnitude <= 1e+09"),
    "huge integer": (BASE.replace("duration_s = 60.0", "duration_s = " + "9" * 400), "duration_s: expected a number"),
    "nan": (BASE.replace("duration_s = 60.0", "duration_s = nan"), "duration_s: expected a finite number"),
    "negative seed": (BASE.replace("seed = 1", "seed = -1"), "seed: expected a value >= 0"),
    "too many vehicles": (_chain(2) + "".join(f'[[vehicles]]\nname = "x{i}"\ntype = "quad"\nfollow = "v0"\n'
                                              f"offset_m = [-1.0, {2.0 * i}, 0.0]\n" for i in range(70)),
                          "vehicles: 72 vehicles, more than the limit of 64"),
    "3000 chained followers": (_chain(3000), "vehicles: 3000 vehicles, more than the limit of 64"),
    "deep follower chain": (_chain(10), "vehicles[9].follow: 'v9' is more than 8 followers down a chain"),
    "deep nested array": (BASE + "x = " + "[" * 100_000 + "]" * 100_000 + "\n", "nested more than 12"),
    "deep inline tables": (BASE + "x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n", "nested more than 12"),
    "deep dotted key": (".".join(["a"] * 50_000) + " = 1\n" + BASE, "a dotted key more than 12 levels deep"),
    "deep table headers": (BASE + "[" + ".".join(["t"] * 40) + "]\n", "a dotted key more than 12 levels deep"),
    "file over 1 MiB": (BASE + "# " + "x" * (1 << 20) + "\n", "more than the limit of 1048576 (1 MiB)"),
    "too many waypoints": (MINI + "[trajectory]\nkind = \"waypoints\"\nwaypoints_ned_m = ["
                           + ", ".join("[1.0, 2.0, -3.0]" for _ in range(1001)) + "]\n",
                           "trajectory.waypoints_ned_m: 1001 waypoints"),
    "too many report times": (BASE.replace("at_s = [45.0]", "at_s = [" + ", ".join(["1.0"] * 101) + "]"),
                              "report.at_s: 101 times, more than the limit of 100"),
    "memory budget": (_chain(2).replace("duration_s = 1.0", "duration_s = 1800.0") + "".join(
        f'[[vehicles]]\nname = "x{i}"\ntype = "quad"\nfollow = "v0"\noffset_m = [-1.0, {2.0 * i}, 0.0]\n'
        for i in range(60)), "MiB of arrays, more than the limit of 512 MiB"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_an_unphysical_or_oversized_mission_is_a_one_line_error(case, tmp_path, capsys) -> None:
    text, fragment = CASES[case]
    path = tmp_path / "m.toml"
    path.write_text(text)
    t0 = time.perf_counter()
    assert main(["mission", "check", str(path)]) == 2
    assert time.perf_counter() - t0 < 5.0
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0] and fragment in lines[0], lines[0]


def test_the_shipped_missions_are_within_the_bounds() -> None:
    for path in sorted(PAPER.parent.glob("*.toml")):
        mission = load_mission(path)
        assert mission_limits.run_bytes(mission) < mission_limits.MEMORY_BUDGET_BYTES / 4


def test_the_memory_estimate_covers_what_simulate_allocates() -> None:
    """run_bytes against the arrays simulate actually sizes by the duration (paper mission, 100 s)."""
    import dataclasses
    import tracemalloc

    from autopilot import inprocess
    from autopilot.formation_loop import FormationLoop
    from sitl import kernel

    mission = dataclasses.replace(load_mission(PAPER), duration_s=100.0)
    tracemalloc.start()
    loop = FormationLoop.from_mission(mission)
    rovers = sum(v.type == "rover" for v in loop.vehicles)
    n = int(mission.duration_s * 1000)
    arr = kernel.KernelArrays(len(loop.vehicles) - rovers, rovers, len(loop.vehicles), 2, n // 10 + 1)
    inprocess._plant_arrays(mission, loop, arr, n, 1e-3, 0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert 0.8 * peak < mission_limits.run_bytes(mission) < 2.0 * peak
