"""The campaign on a separately started `dask scheduler` and `dask worker` (the real distributed path)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from campaign_helpers import SMOKE_CAMPAIGN, formation, free_port, journal, metric_columns, start, stop

from autopilot.campaign.rows import iter_rows
from autopilot.campaign.spec import load_campaign
from autopilot.campaign.worker import Task, run_task

DASK = str(Path(sys.executable).with_name("dask"))


@pytest.mark.timeout(120)
def test_campaign_on_an_external_scheduler_matches_in_process_runs(tmp_path):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = start([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
    worker = None
    try:
        worker = start(
            [
                DASK,
                "worker",
                address,
                "--host",
                "127.0.0.1",
                "--nworkers",
                "2",
                "--nthreads",
                "1",
                "--no-dashboard",
                "--memory-limit",
                "1GiB",
            ]
        )
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)  # the sync point: both workers registered
        out = tmp_path / "sweep"
        res = formation(
            "sweep", str(SMOKE_CAMPAIGN), "--out", str(out), "--scheduler", address, "--no-plots", timeout=90
        )
        assert res.returncode == 0, res.stderr
        assert "ran 20 rows" in res.stdout and "on 2 workers" in res.stdout
    finally:
        if worker is not None:
            stop(worker)
        stop(scheduler)
    records = {r["row"]: r for r in journal(out)}
    campaign = load_campaign(SMOKE_CAMPAIGN)
    for row in list(iter_rows(campaign))[::5]:  # four rows again, in this process: bit for bit the same
        table = next(s.table for s in campaign.scenarios if str(s.mission) == row.mission)
        expected = run_task(Task(row, table, campaign.fail_final_error_m))
        assert metric_columns(records[row.row_id]) == metric_columns(expected)


@pytest.mark.timeout(30)
def test_unreachable_scheduler_is_a_one_line_error(tmp_path):
    res = formation(
        "sweep", str(SMOKE_CAMPAIGN), "--out", str(tmp_path / "x"), "--scheduler", f"tcp://127.0.0.1:{free_port()}"
    )
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and "--scheduler" in res.stderr and "cannot connect" in res.stderr
