"""`formation fly --lockstep` with link faults repeats bit for bit for one seed; the fault flags reach the SITL."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from companion_helpers import PAPER, read_tlog, sent, short_paper_mission

from autopilot.cli import main
from autopilot.companion.bundled import bundled_vehicles
from autopilot.mission import load_mission
from sitl.faults import Faults

pytestmark = pytest.mark.timeout(180)

VEHICLES = ("leader", "f1", "f2", "ugv")
WALL_TIME_KEYS = {"loop", "realtime_factor"}  # measured on the wall clock: the only keys that may differ


def _without_wall_time(doc: dict) -> dict:
    doc = {k: v for k, v in doc.items() if k not in WALL_TIME_KEYS}
    for result in doc["results"].values():
        for key in WALL_TIME_KEYS:
            result.pop(key, None)
    return doc


def _fly(mission: Path, out: Path, *faults: str) -> dict:
    args = ["fly", str(mission), "--gains", "tuned", "--lockstep", "--no-plots", "--out", str(out), *faults]
    assert main(args) == 0
    return json.loads((out / "metrics.json").read_text())


def test_two_lockstep_runs_with_latency_and_loss_and_one_seed_are_identical(tmp_path, capsys) -> None:
    mission = short_paper_mission(tmp_path, duration_s=6.0, onset_s=3.0, report_s=5.0)
    faults = ("--link-latency-ms", "20", "--link-loss", "0.05", "--seed", "11")
    first, second = (_fly(mission, tmp_path / name, *faults) for name in ("a", "b"))
    capsys.readouterr()
    assert first["link"]["leader"]["loss_ratio"] > 0.0  # the faults were on
    assert _without_wall_time(first) == _without_wall_time(second)
    for name in VEHICLES:  # .tlog stamps are companion (simulation) time in lockstep: byte for byte
        assert (tmp_path / "a" / f"{name}.tlog").read_bytes() == (tmp_path / "b" / f"{name}.tlog").read_bytes(), name
    setpoints = [m._timestamp for m in sent(read_tlog(tmp_path / "a" / "leader.tlog"), "SET_ATTITUDE_TARGET")]
    assert len(setpoints) == len(set(setpoints))  # one per loop tick: no stream keep-alive beside the loop's own
    other = _fly(mission, tmp_path / "c", *faults[:-1], "12")
    assert _without_wall_time(other) != _without_wall_time(first)  # another seed, other draws


@pytest.mark.asyncio
async def test_jitter_duplicate_reorder_and_seed_reach_the_bundled_sitl(tmp_path) -> None:
    mission = load_mission(PAPER)
    async with bundled_vehicles(mission, gains="tuned", rate_hz=100.0, out_dir=tmp_path, lockstep=True,
                                latency_s=0.02, loss=0.05, jitter_s=0.004, duplicate=0.01, reorder=0.02,
                                seed=42) as sitl:
        config = sitl.server.config
        assert config.seed == 42
        expected = Faults(loss=0.05, latency_s=0.02, jitter_s=0.004, duplicate=0.01, reorder=0.02)
        assert config.faults.uplink == expected and config.faults.downlink == expected
        assert sitl.command_policy.timeout_s == pytest.approx(0.1 + 2 * 0.024)


@pytest.mark.parametrize(("args", "message"), [
    (["--link-jitter-ms", "-1"], "--link-jitter-ms: expected 0..1000 ms"),
    (["--link-duplicate", "1.5"], "--link-duplicate: expected a probability in [0, 1]"),
    (["--link-reorder", "-0.1"], "--link-reorder: expected a probability in [0, 1]"),
])
def test_bad_fault_options_are_user_errors(args, message, tmp_path, capsys) -> None:
    assert main(["fly", str(PAPER), "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("flag", [["--link-jitter-ms", "5"], ["--link-duplicate", "0.1"], ["--link-reorder", "0.1"],
                                  ["--seed", "3"]])
def test_fault_options_are_refused_with_urls(flag, tmp_path, capsys) -> None:
    urls = [f"--connect={n}=udpin://127.0.0.1:{14540 + i}" for i, n in enumerate(VEHICLES)]
    assert main(["fly", str(PAPER), "--out", str(tmp_path), *flag, *urls]) == 2
    assert f"{flag[0]}: only for the bundled SITL" in capsys.readouterr().err
