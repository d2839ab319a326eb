"""Optional JIT for the control laws.

The laws are written as plain numpy/math functions on scalars and small arrays.  When numba is
importable (it is a dependency) they are compiled with ``numba.njit`` so that the in-process
simulator can run its 1 kHz inner loop fast; with ``MAVFORMATION_NO_JIT=1`` they stay plain
Python, which is handy for debugging and proves the laws do not depend on the JIT.

numba's on-disk cache is keyed by the file of each function only, so a change in a law that a
cached kernel inlined would go unnoticed.  The cache therefore lives in a directory named by a
hash of every source file of the folders that hold jitted code (``JIT_SOURCE_DIRS``), under
``$MAVFORMATION_CACHE`` or ``~/.cache/mavformation``.

``jit_signature(sig)`` compiles a function for one explicit signature and wraps it as a numba
first-class function (``FunctionType(sig)``): a jitted kernel that takes it as an argument
compiles once for every function of that signature and stays in the on-disk cache across
processes (a plain dispatcher argument would make the kernel miss the cache in every process).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path

ENABLED = os.environ.get("MAVFORMATION_NO_JIT", "") in ("", "0")

_ROOT = Path(__file__).resolve().parents[2]
JIT_SOURCE_DIRS = ("autopilot/control", "sitl")  # every module that holds jitted code lives here


def _cache_dir() -> str:
    digest = hashlib.sha256()
    for folder in JIT_SOURCE_DIRS:
        for path in sorted((_ROOT / folder).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    base = os.environ.get("MAVFORMATION_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "mavformation")
    return os.path.join(base, "numba-" + digest.hexdigest()[:16])


if ENABLED:
    try:
        import numba as _numba
    except ImportError:  # pragma: no cover - numba is a declared dependency
        ENABLED = False

if ENABLED:
    _numba.config.CACHE_DIR = _cache_dir()  # type: ignore[attr-defined]  # numba.config sets its names at import

    def jit(fn):
        """Compile ``fn`` in nopython mode, cached on disk (see the module docstring)."""
        return _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)

    from numba.core.errors import NumbaExperimentalFeatureWarning
    from numba.core.types.function_type import WrapperAddressProtocol
    from numba.experimental.function_type import _get_wrapper_address

    warnings.filterwarnings("ignore", message="First-class function type feature is experimental",
                            category=NumbaExperimentalFeatureWarning)

    class FirstClassFunction(WrapperAddressProtocol):
        """A compiled function that numba types as ``FunctionType(signature)``; callable from Python."""

        def __init__(self, dispatcher, signature) -> None:
            self.dispatcher = dispatcher
            self._signature = signature
            self._address: int | None = None
            self.__name__ = dispatcher.__name__
            self.__doc__ = dispatcher.__doc__

        def __wrapper_address__(self) -> int:
            if self._address is None:  # compiled (or loaded from the cache) on first use
                self.dispatcher.compile(self._signature.args)
                self._address = _get_wrapper_address(self.dispatcher, self._signature)
            return self._address

        def signature(self):
            return self._signature

        def __call__(self, *args):
            return self.dispatcher(*args)

        def __deepcopy__(self, memo) -> FirstClassFunction:
            return self  # compiled code is immutable

    def jit_signature(signature):
        """Decorator: ``fn`` as a first-class function of ``signature``, compiled (cached on disk) on first use."""

        def wrap(fn):
            return FirstClassFunction(_numba.njit(cache=True, nogil=True, error_model="numpy")(fn), signature)

        return wrap

    def compiled_entry(dispatcher, *args):
        """``dispatcher``'s compiled overload for ``args``: a callable that skips numba's argument typing.

        Typing a bundle of arrays and a first-class function costs tens of microseconds per call from
        Python; a loop that calls a kernel with arguments of fixed types (the companion, each tick)
        types them once here and calls the entry point after.  Arguments of other types must not
        be passed to the result.
        """
        types = tuple(_numba.typeof(a) for a in args)
        dispatcher.compile(types)
        return dispatcher.overloads[types].entry_point

else:

    def jit(fn):
        return fn

    def jit_signature(signature):
        return jit

    def compiled_entry(dispatcher, *args):
        return dispatcher
