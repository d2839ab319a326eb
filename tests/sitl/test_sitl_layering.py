"""Layering: the SITL imports only the control laws, never missions, the planner or the companion."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

FORBIDDEN = ("shapely", "autopilot.mission", "autopilot.inspection", "autopilot.formation_loop",
             "autopilot.companion")


@pytest.mark.parametrize("module", ["sitl.server", "sitl.cli", "sitl.firmware", "sitl.kernel", "sitl.plant"])
def test_importing_a_sitl_module_loads_nothing_above_the_control_laws(module: str) -> None:
    code = (f"import json, sys; import {module}; "
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('shapely', 'autopilot'))))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    loaded = json.loads(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                                       env=env).stdout)
    bad = [m for m in loaded if any(m == f or m.startswith(f + ".") for f in FORBIDDEN)]
    assert not bad
    assert all(m in ("autopilot", "autopilot.control") or m.startswith("autopilot.control.") for m in loaded), loaded
