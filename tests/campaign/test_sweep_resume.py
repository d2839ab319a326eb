"""A campaign killed mid-run resumes: no finished row is lost, none is run again."""

from __future__ import annotations

import json
import signal
import sys
import time

import pytest
from campaign_helpers import formation, journal, start, stop

ROWS = 60
CAMPAIGN = f"""
name = "resume"
controllers = ["ansts", "pid"]
[[scenarios]]
mission = "SMOKE"
[monte_carlo]
runs = {ROWS // 2}
rng_seed = 5
"plant.a_scale" = {{ uniform = [1.0, 3.0] }}
"disturbance.onset_s" = {{ uniform = [0.5, 2.0] }}
"""


def _lines(path):
    return path.read_bytes().count(b"\n") if path.is_file() else 0


@pytest.mark.timeout(120)
def test_killed_campaign_resumes_without_losing_or_redoing_rows(tmp_path, campaign_file):
    c = campaign_file(CAMPAIGN)
    out = tmp_path / "sweep"
    proc = start(
        [
            sys.executable,
            "-m",
            "autopilot.cli",
            "sweep",
            str(c),
            "--out",
            str(out),
            "--workers",
            "1",
            "--batch",
            "1",
            "--no-plots",
        ]
    )
    deadline = time.monotonic() + 60
    try:
        while _lines(out / "rows.jsonl") < 5:  # wait for the condition "5 rows finished", then kill
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "no rows within 60 s"
            time.sleep(0.02)
    finally:
        stop(proc, signal.SIGKILL)  # the sweep, its cluster and its workers, without warning
    assert proc.returncode == -signal.SIGKILL
    first = journal(out)
    finished = {r["row"] for r in first}
    assert 5 <= len(finished) < ROWS, len(finished)
    before = (out / "rows.jsonl").read_bytes()

    res = formation("sweep", str(c), "--out", str(out), "--workers", "1", "--no-plots", timeout=90)
    assert res.returncode == 0, res.stderr
    after = journal(out)
    rows = [r["row"] for r in after]
    assert sorted(rows) == list(range(ROWS))  # every row once: none lost, none run twice
    assert (out / "rows.jsonl").read_bytes().startswith(before.rstrip(b"\n").rsplit(b"\n", 1)[0])  # kept as written
    assert f"ran {ROWS - len(finished)} rows" in res.stdout
    by_row = {r["row"]: r for r in after}
    assert all(by_row[r["row"]] == r for r in first)
    assert json.loads((out / "campaign.json").read_text())["rows"] == ROWS


@pytest.mark.timeout(60)
def test_resume_into_a_folder_of_another_campaign_is_refused(tmp_path, campaign_file):
    out = tmp_path / "sweep"
    small = CAMPAIGN.replace(f"runs = {ROWS // 2}", "runs = 2")
    assert (
        formation(
            "sweep", str(campaign_file(small)), "--out", str(out), "--workers", "1", "--batch", "1", "--no-plots"
        ).returncode
        == 0
    )
    other = campaign_file(small.replace("rng_seed = 5", "rng_seed = 6"), "other.toml")
    res = formation("sweep", str(other), "--out", str(out), "--workers", "1", "--no-plots")
    assert res.returncode == 2 and "different campaign" in res.stderr and res.stderr.count("\n") == 1
