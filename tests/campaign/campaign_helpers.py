"""Helpers of the campaign tests: capped subprocesses with this worktree's code, free ports, journals."""

from __future__ import annotations

import contextlib
import json
import os
import resource
import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "missions" / "trials" / "smoke.toml"
SMOKE_CAMPAIGN = ROOT / "missions" / "trials" / "smoke-campaign.toml"
MEMORY_CAP_BYTES = 3 << 30  # RLIMIT_AS of every process a test starts (dask workers inherit it)


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


def env() -> dict[str, str]:
    """This worktree's code and the suite's numba cache for every child process."""
    out = dict(os.environ)
    out["PYTHONPATH"] = str(ROOT) + (os.pathsep + out["PYTHONPATH"] if out.get("PYTHONPATH") else "")
    return out


def start(args: list[str], **kw) -> subprocess.Popen:
    """A capped child in its own process group (``stop`` ends it and its children)."""
    return subprocess.Popen(args, env=env(), preexec_fn=_cap, start_new_session=True, **kw)


def run(args: list[str], timeout: float = 50.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        args, env=env(), preexec_fn=_cap, capture_output=True, text=True, timeout=timeout, cwd=ROOT, check=False
    )


def formation(*args: str, timeout: float = 50.0) -> subprocess.CompletedProcess:
    return run([sys.executable, "-m", "autopilot.cli", *args], timeout=timeout)


def stop(proc: subprocess.Popen, sig: int = 15) -> None:
    """Signal ``proc``'s process group (it and every child it started), then reap it."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.wait(timeout=5)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def journal(out: Path) -> list[dict]:
    """The parsed records of a results folder's rows.jsonl (unreadable lines left out)."""
    records = []
    for line in (out / "rows.jsonl").read_text().splitlines():
        try:
            records.append(json.loads(line))
        except ValueError:
            continue
    return records


def metric_columns(record: dict) -> dict:
    """A record without what legitimately differs between two runs of a row (its wall time)."""
    return {k: v for k, v in record.items() if k != "wall_s"}
