"""Every shipped mission passes `mission check` and is flown by ANSTS-SMC within 0.1 m of its reference."""

from __future__ import annotations

import json

import numpy as np
import pytest
from inspection_helpers import INSPECTION_MISSIONS, MISSIONS, SHIPPED
from rich.console import Console

from autopilot.cli import main
from autopilot.inspection.checks import check_mission
from autopilot.mission import load_mission
from autopilot.simulate import coverage_reports, run_simulation

MAX_QUAD_ERROR_M = 0.1


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_mission_passes_check(path, capsys):
    assert main(["mission", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "ok" in out and "duration" in out


@pytest.mark.parametrize("path", INSPECTION_MISSIONS, ids=lambda p: p.stem)
def test_inspection_mission_summary(path):
    summary = check_mission(load_mission(path))
    assert summary.rows_covered == summary.rows
    assert summary.coverage.fraction >= 0.99
    assert summary.passes >= 2


def design_rate_hz(mission) -> float:
    """An inspection mission at the companion's loop rate (`fly`, 100 Hz); the paper scenario at
    `simulate`'s (1 kHz, what its paper gains are designed for)."""
    return mission.resolve_rate_hz("fly" if mission.inspection is not None else "simulate")


@pytest.fixture(scope="module")
def flown():
    """ANSTS-SMC runs of every shipped mission with its [controller] gains at its design rate."""
    out = {}
    for path in SHIPPED:
        mission = load_mission(path)
        _, runs, raw = run_simulation(mission, ["ansts"], gains=None, rate_hz=design_rate_hz(mission), delay_ms=0.0,
                                      seed=None, console=Console(quiet=True), show_progress=False)
        out[path.stem] = (mission, runs, raw["ansts"])
    return out


@pytest.mark.parametrize("name", [p.stem for p in SHIPPED])
def test_every_quad_tracks_its_reference(flown, name):
    mission, runs, raw = flown[name]
    errors = {tr.name: float(np.linalg.norm(tr.error, axis=1).max()) for tr in runs["ansts"] if tr.kind == "quad"}
    figures = ", ".join(f"{n} {e * 1000:.1f} mm" for n, e in errors.items())
    assert max(errors.values()) < MAX_QUAD_ERROR_M, f"{name}: max |e| per quad: {figures}"
    assert raw.t[-1] == pytest.approx(mission.duration_s, abs=0.011)


def test_small_park_coverage(flown):
    mission, runs, _ = flown["solar-small"]
    report = coverage_reports(mission, runs)["ansts"]
    assert report.fraction >= 0.98, f"coverage {report.fraction:.2%}, gaps {report.gaps}"
    assert len(report.per_row) == 6


def test_large_park_coverage_under_gusts(flown):
    mission, runs, _ = flown["solar-large"]
    assert mission.disturbance.gust is not None
    report = coverage_reports(mission, runs)["ansts"]
    assert report.fraction >= mission.inspection.min_coverage, f"coverage {report.fraction:.2%}"


def test_simulate_writes_coverage(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(MISSIONS / "solar-small.toml"), "--rate", "100", "--out", str(out)]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    coverage = doc["coverage"]["ansts"]
    assert coverage["fraction"] >= 0.98
    assert set(coverage["per_row"]) == {str(i) for i in range(1, 7)}
    assert isinstance(coverage["gaps"], list)
    assert (out / "coverage_ansts.png").stat().st_size > 10_000
    assert "of the panel area imaged" in capsys.readouterr().out


def test_simulate_without_inspection_has_no_coverage(tmp_path):
    out = tmp_path / "out"
    assert main(["simulate", str(MISSIONS / "paper-spiral.toml"), "--out", str(out), "--no-plots"]) == 0
    assert "coverage" not in json.loads((out / "metrics.json").read_text())
