"""Bad campaign files and bad --set values: one-line errors naming the key, exit status 2, nothing run."""

from __future__ import annotations

import pytest
from campaign_helpers import SMOKE

from autopilot.cli import main

GOOD = """
name = "bad"
[[scenarios]]
mission = "SMOKE"
"""

CASES = [
    ("grids = 1\n", "grids: unknown key"),
    ('[grid]\n"plant.a_scal" = [1.0]\n', "grid.plant.a_scal: "),
    ('[grid]\n"plant.a_scale" = [-1.0]\n', "grid.plant.a_scale: "),
    ('[grid]\n"plant.a_scale" = 2.0\n', "grid.plant.a_scale: expected a non-empty list"),
    ('[grid]\n"plant..a" = [1]\n', "expected a dotted mission key"),
    ('[grid]\n"vehicles.f9.start_yaw_rad" = [1.0]\n', "no entry named 'f9'"),
    ("[monte_carlo]\nruns = 0\n", "monte_carlo.runs: expected an integer"),
    ('[monte_carlo]\nruns = 3\n"plant.a_scale" = { triangular = [1, 2] }\n', "monte_carlo.plant.a_scale.triangular"),
    ('[monte_carlo]\nruns = 3\n"plant.a_scale" = { uniform = [3.0, 1.0] }\n', "low <= high"),
    ('[monte_carlo]\nruns = 3\n"plant.a_scale" = { uniform = [1.0] }\n', "expected a list of 2 numbers"),
    ('[monte_carlo]\nruns = 3\n"simulate.delay_ms" = { uniform = [0.0, 5000.0] }\n', "simulate.delay_ms"),
    ('[grid]\n"simulate.jitter" = [1]\n', "unknown simulate option"),
    ('controllers = ["nope"]\n', "unknown controller 'nope'"),
    ("seeds = [-1]\n", "seeds: expected integers >= 0"),
    ("fail_final_error_m = 0\n", "fail_final_error_m: expected a number > 0"),
]


def _check(capsys, path, *fragments, argv=()):
    assert main(["sweep", str(path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    for fragment in fragments:
        assert fragment in err, err
    return err


@pytest.mark.timeout(60)
@pytest.mark.parametrize(("extra", "fragment"), CASES)
def test_bad_campaign_key_is_a_one_line_error(tmp_path, capsys, campaign_file, extra, fragment):
    path = campaign_file(GOOD + extra if extra.startswith("[") else extra + GOOD)  # top-level keys go first
    _check(capsys, path, str(path), fragment)
    assert not (tmp_path / "out").exists()


@pytest.mark.timeout(30)
def test_bad_campaign_files(tmp_path, capsys, campaign_file):
    _check(capsys, tmp_path / "missing.toml", "no such campaign file")
    _check(capsys, campaign_file("name = [\n"), "invalid TOML")
    _check(capsys, campaign_file('name = "x"\n'), "scenarios: expected one or more [[scenarios]]")
    _check(capsys, campaign_file('[[scenarios]]\nmission = "nope.toml"\n'), "scenarios[0].mission", "no such mission")
    _check(capsys, campaign_file('[[scenarios]]\nmission = "SMOKE"\nfamly = "x"\n'), "scenarios[0].famly: unknown key")
    _check(capsys, campaign_file(GOOD), "row 5: the campaign has rows 0..0", argv=("--show-row", "5"))


@pytest.mark.timeout(30)
def test_bad_set_values_of_simulate(tmp_path, capsys):
    out = ["--out", str(tmp_path / "o"), "--no-plots"]
    for item, fragment in [
        ("plant", "expected KEY.PATH=VALUE"),
        ("plant.a_scale=[1,", "expected a TOML value"),
        ("plant.a_scale=-2", "plant.a_scale: expected a value > 0"),
        ("vehicles.7.name=x", "index 7 out of range"),
    ]:
        assert main(["simulate", str(SMOKE), "--set", item, *out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and fragment in err, err
