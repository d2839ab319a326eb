"""What `formation simulate` prints: every unit label renders, errors in mm, Table 4 beside ours with ✔/✘."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from autopilot.cli import main
from autopilot.report import NO_DISTURBANCE, PAPER_TABLE4_M, print_report

MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral.toml"
UNIT_LABELS = ("tracking error |e| [mm]", "ANSTS-SMC [mm]", "e_X leader @ 45.0 s", "max e_xy after onset [mm]",
               "settling [s]", "rms e_xy [mm]", "thrust var [N/s]", "tilt cmd var [rad/s]", "rms offset error [mm]")


def _vehicle(e: float) -> dict:
    return {"abs_error_at": {"45.0": {"x": e, "y": 2 * e, "z": 0.0}}, "rms_error_m": {"x": e, "y": e, "z": 0.0},
            "max_xy_error_after_disturbance_m": 3 * e, "settling_time_s": 1.5,
            "thrust_total_variation_per_s": 0.5, "tilt_cmd_total_variation_per_s": 0.25}


def _results() -> dict[str, dict]:
    return {c: {"vehicles": {n: _vehicle(0.004) for n in ("leader", "f1", "f2")},
                "formation": {"rms_offset_error_m": 0.002}} for c in ("ansts", "ast")}


def _render(disturbed: bool = True) -> str:
    console = Console(record=True, width=200)
    print_report(console, "paper-spiral", _results(), (45.0,), disturbed=disturbed)
    return console.export_text()


def test_every_unit_label_renders_and_errors_are_in_mm() -> None:
    text = _render()
    for unit_label in UNIT_LABELS:
        assert unit_label in text, (unit_label, text)
    assert "4.0" in text and "8.0" in text and "12.0" in text  # 4 mm, 8 mm, 12 mm
    assert "0.0040" not in text


def test_a_mission_without_disturbance_says_so() -> None:
    text = _render(disturbed=False)
    assert NO_DISTURBANCE in text
    assert "max e_xy after onset" not in text and "never" not in text


def test_simulate_all_prints_gain_set_rate_and_table4_beside_ours(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "200")  # rich's console width: no header wrapped
    assert main(["simulate", str(MISSION), "--controller", "all", "--rate", "100", "--no-plots",
                 "--out", str(tmp_path / "run")]) == 0
    printed = capsys.readouterr().out
    assert "gain set 'paper'" in printed and "loop rate 100 Hz" in printed
    assert "Table 4" in printed and "ANSTS-SMC Table 4 [mm]" in printed and "AST-SMC Table 4 [mm]" in printed
    assert "✔" in printed or "✘" in printed
    rows = [line for line in printed.splitlines() if "e_Y f1 " in line and ("✔" in line or "✘" in line)]
    assert rows, printed
    paper_mm = f"{PAPER_TABLE4_M['ansts'][('f1', 'y')] * 1e3:.0f}"
    assert paper_mm in rows[0]
    for unit_label in ("[mm]", "[s]", "[N/s]", "[rad/s]"):
        assert unit_label in printed
