"""Optional JIT for the control laws.

The laws are written as plain numpy/math functions on scalars and small arrays.  When numba is
importable (it is a dependency) they are compiled with ``numba.njit`` so that the in-process
simulator can run its 1 kHz inner loop fast; with ``MAVFORMATION_NO_JIT=1`` they stay plain
Python, which is handy for debugging and proves the laws do not depend on the JIT.

numba's on-disk cache is keyed by the file of each function only, so a change in a law that a
cached kernel inlined would go unnoticed.  The cache therefore lives in a directory named by a
hash of every source file that holds jitted code (``JIT_SOURCES``), under ``$MAVFORMATION_CACHE``
or ``~/.cache/mavformation``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

ENABLED = os.environ.get("MAVFORMATION_NO_JIT", "") in ("", "0")

_ROOT = Path(__file__).resolve().parents[2]
JIT_SOURCES = (
    "autopilot/control/smc.py", "autopilot/control/params.py", "autopilot/control/attitude.py",
    "autopilot/control/position.py", "autopilot/control/pid.py", "autopilot/control/formation.py",
    "autopilot/control/ugv.py", "autopilot/control/loop.py", "sitl/physics.py", "sitl/kernel.py",
    "sitl/vehicle_model.py",
)


def _cache_dir() -> str:
    digest = hashlib.sha256()
    for rel in JIT_SOURCES:
        path = _ROOT / rel
        if path.exists():
            digest.update(path.read_bytes())
    base = os.environ.get("MAVFORMATION_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "mavformation")
    return os.path.join(base, "numba-" + digest.hexdigest()[:16])


if ENABLED:
    try:
        import numba as _numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        ENABLED = False

if ENABLED:
    _numba.config.CACHE_DIR = _cache_dir()

    def jit(fn):
        """Compile ``fn`` in nopython mode, cached on disk (see the module docstring)."""
        return _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)

else:

    def jit(fn):
        return fn
