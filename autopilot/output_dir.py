"""Where a run writes: its own folder under the output root, and ``latest`` pointing at the newest.

`simulate` and `fly` write into ``<root>/<mission-name>-<UTC time>/`` (e.g.
``out/paper-spiral-20261215T153000Z/``; ``-2``, ``-3`` … when that folder exists, so two runs in the
same second never share one).  ``<root>`` is ``./out``, or ``$MAVFORMATION_OUT_ROOT``.  ``<root>/latest``
is a symlink to the newest run folder, replaced atomically; where symlinks fail, ``<root>/latest.txt``
holds its path.  ``--out DIR`` writes into ``DIR`` itself, as given (no run folder, no ``latest``).
"""

from __future__ import annotations

import contextlib
import os
import re
from datetime import UTC, datetime
from pathlib import Path

OUT_ROOT_ENV = "MAVFORMATION_OUT_ROOT"
DEFAULT_ROOT = Path("out")
LATEST = "latest"


def output_root() -> Path:
    """The default output root: ``$MAVFORMATION_OUT_ROOT``, else ``./out``."""
    return Path(os.environ.get(OUT_ROOT_ENV) or DEFAULT_ROOT)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "run"


def run_dir(mission_name: str, out: Path | None, now: datetime | None = None) -> Path:
    """The folder a run writes into, created: ``out`` itself if given, else a new run folder under the root
    (``latest`` then points at it)."""
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        return out
    root = output_root()
    root.mkdir(parents=True, exist_ok=True)
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    base = f"{_slug(mission_name)}-{stamp}"
    for n in range(1, 10_000):
        folder = root / (base if n == 1 else f"{base}-{n}")
        try:
            folder.mkdir()  # atomic: a concurrent run gets FileExistsError and the next suffix
        except FileExistsError:
            continue
        point_latest(root, folder)
        return folder
    raise FileExistsError(f"{root / base}: too many runs in one second")


def point_latest(root: Path, folder: Path) -> None:
    """``root/latest`` -> ``folder`` (a relative symlink, replaced atomically); else ``root/latest.txt``."""
    link = root / LATEST
    tmp = root / f".{LATEST}.{os.getpid()}"
    try:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(folder.name, target_is_directory=True)
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        text_tmp = root / f".{LATEST}.txt.{os.getpid()}"
        text_tmp.write_text(f"{folder.resolve()}\n")
        os.replace(text_tmp, root / f"{LATEST}.txt")
