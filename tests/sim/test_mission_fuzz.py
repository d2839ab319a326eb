"""Mutated mission files never crash or hang `mission check` or `simulate` (tests/sim/mission_fuzz.py).

Each batch runs in its own interpreter with its address space capped at 3 GiB, so a mission that
allocates without bound fails the batch instead of the machine.  1 100 examples in all (about
25 s on 2 cores); most fail validation in milliseconds, the ones that pass are simulated for 0.5 s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RUNNER = Path(__file__).with_name("mission_fuzz.py")


@pytest.mark.parametrize(("seed", "examples", "simulate_max"), [(1, 600, 10), (2, 500, 10)])
def test_mutated_missions_exit_0_or_2(seed: int, examples: int, simulate_max: int) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, str(RUNNER), "--examples", str(examples), "--seed", str(seed),
         "--simulate-max", str(simulate_max), "--memory-gib", "3"],
        capture_output=True, text=True, timeout=240, env=env, cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    stats = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"seed {seed}: {stats['examples']} examples, {stats['checked_ok']} passed the check, "
          f"{stats['simulated']} simulated, slowest {stats['slowest_s']} s, {stats['wall_s']} s")
    assert stats["failures"] == [], json.dumps(stats["failures"][:3], indent=1)
    assert stats["examples"] == examples
    assert stats["simulated"] >= 1  # some mutants are valid missions and get simulated
