"""Where runs write: their own folder under the output root (never shared), ``latest`` at the newest."""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path

import pytest

from autopilot import output_dir
from autopilot.cli import main
from autopilot.output_dir import OUT_ROOT_ENV, run_dir

MISSION = Path(__file__).resolve().parents[1] / "missions" / "paper-spiral.toml"
NOW = datetime(2026, 12, 15, 15, 30, 0, tzinfo=UTC)


def test_two_runs_in_the_same_second_never_share_a_folder(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(OUT_ROOT_ENV, str(tmp_path / "root"))
    first, second = run_dir("paper spiral", None, NOW), run_dir("paper spiral", None, NOW)
    assert first.name == "paper-spiral-20261215T153000Z" and second.name == "paper-spiral-20261215T153000Z-2"
    assert first.is_dir() and second.is_dir()
    latest = tmp_path / "root" / "latest"
    assert latest.is_symlink() and latest.resolve() == second.resolve()
    assert not list((tmp_path / "root").glob(".latest*"))  # the temporary link was renamed over it


def test_out_wins_as_given_and_leaves_latest_alone(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    given = run_dir("paper-spiral", tmp_path / "mine" / "deep")
    assert given == tmp_path / "mine" / "deep" and given.is_dir()
    assert not (tmp_path / "out").exists()


def test_without_symlinks_latest_txt_names_the_newest(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(OUT_ROOT_ENV, str(tmp_path))

    def no_symlinks(*args: object, **kwargs: object) -> None:
        raise OSError("symlinks not supported")

    monkeypatch.setattr(os, "symlink", no_symlinks)
    run_dir("m", None, NOW)
    newest = run_dir("m", None, NOW)
    assert (tmp_path / "latest.txt").read_text().strip() == str(newest.resolve())
    assert not (tmp_path / "latest").exists()


def test_the_default_root_is_out_in_the_working_directory(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(OUT_ROOT_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    assert output_dir.output_root() == Path("out")


@pytest.mark.timeout(300)
def test_two_simulate_runs_write_two_folders_and_latest_is_the_second(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.delenv(OUT_ROOT_ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # the default root: ./out
    for _ in range(2):
        assert main(["simulate", str(MISSION), "--rate", "100", "--no-plots"]) == 0
    runs = sorted(p for p in (tmp_path / "out").iterdir() if not p.is_symlink())
    assert len(runs) == 2 and all(p.name.startswith("paper-spiral-") for p in runs)
    latest = (tmp_path / "out" / "latest").resolve()
    assert latest == max(runs, key=lambda p: (len(p.name), p.name)).resolve()  # the second (a suffix if same second)
    for run in runs:
        assert [p.name for p in run.iterdir()] == ["metrics.json"]
        assert json.loads((run / "metrics.json").read_text())["mode"] == "simulate"
    assert f"wrote out/{latest.name}/metrics.json" in capsys.readouterr().out.replace("\n", "")
