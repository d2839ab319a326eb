"""`mission check` warnings: a path cut short by duration_s, a path beyond the airframe, segment timing."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.inspection.checks import check_mission
from autopilot.inspection.cli import add_arguments, run
from autopilot.mission import load_mission

WAYPOINTS = """
name = "wp"
duration_s = {duration}
[trajectory]
kind = "waypoints"
start_ned_m = [0.0, 0.0, -5.0]
waypoints_ned_m = [[20.0, 0.0, -5.0], [20.0, 10.0, -5.0]]
speed_mps = {speed}
[[vehicles]]
name = "lead"
type = "quad"
"""


def _mission(tmp_path: Path, duration: float, speed: float):
    path = tmp_path / "wp.toml"
    path.write_text(WAYPOINTS.format(duration=duration, speed=speed), encoding="utf-8")
    return path, load_mission(path)


def test_segment_timing_is_length_times_1875_over_speed(tmp_path: Path) -> None:
    _, mission = _mission(tmp_path, 60.0, 2.0)
    summary = check_mission(mission)
    assert [(k, round(length, 6)) for _, k, length, _ in summary.segments] == [(1, 20.0), (2, 10.0)]
    assert [dt for *_, dt in summary.segments] == pytest.approx([20.0 * 1.875 / 2.0, 10.0 * 1.875 / 2.0])
    assert summary.warnings == ()


def test_duration_before_path_end_warns(tmp_path: Path) -> None:
    _, mission = _mission(tmp_path, 10.0, 2.0)  # path: 28.1 s
    (warning,) = check_mission(mission).warnings
    assert warning.startswith("duration_s: 10 s ends before lead's waypoint path (28.1 s)")


def test_unflyable_path_warns(tmp_path: Path) -> None:
    _, mission = _mission(tmp_path, 60.0, 30.0)
    warnings = check_mission(mission).warnings
    assert any("horizontal acceleration" in w and "airframe can hold" in w for w in warnings)


def test_cli_prints_warning_lines_and_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    path, _ = _mission(tmp_path, 1.0, 30.0)  # path: 2.8 s, and too fast
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert run(parser.parse_args(["check", str(path)])) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if line.startswith("warning: ")]
    assert len(lines) == 2
    assert "waypoint segments" in out and "ok (2" in out


def test_paper_mission_has_no_warnings() -> None:
    summary = check_mission(load_mission(Path(__file__).parents[2] / "missions" / "paper-spiral.toml"))
    assert summary.warnings == () and summary.segments == ()
