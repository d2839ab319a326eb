"""PID cascade + delay compensation: refused while the cascade has a D term (it diverges), stable without.

The D term differentiates the velocity error; with compensation the velocity it reads is the
prediction v + a h, so it differentiates its own last command with gain xy_vel_d h / dt (4 at
1 kHz and 20 ms): the paper spiral left the slot by hundreds of metres.  Measured on the paper
spiral at 1 kHz, 20 ms: D term off and compensated 6.8 cm max error after onset (leader; 5.6 cm
followers), uncompensated with the D term 13.3 cm.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_sim_mission_defaults import fly_args

from autopilot.cli import main
from autopilot.companion.cli import fly_options
from autopilot.errors import UserError
from autopilot.inprocess import simulate
from autopilot.metrics import controller_metrics
from autopilot.mission import load_mission
from autopilot.simulate import traces_from_result

PAPER = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral.toml"
MISSION = load_mission(PAPER)
NO_D = dataclasses.replace(MISSION, gains={"pid": {"xy_vel_d": 0.0, "z_vel_d": 0.0}})


def test_simulate_refuses_pid_compensation_with_a_d_term():
    with pytest.raises(UserError, match="xy_vel_d") as exc:
        simulate(MISSION, controller="pid", delay_ms=20.0, predict_horizon_s=0.02)
    assert "\n" not in str(exc.value)


def test_cli_refuses_with_one_line_and_exit_2(capsys):
    assert (
        main(["simulate", str(PAPER), "--controller", "pid", "--delay-ms", "20", "--compensate-delay", "--no-plots"])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--compensate-delay" in err and "xy_vel_d = 0" in err, err


def test_fly_turns_its_default_compensation_off_for_pid_and_says_so(caplog):
    with caplog.at_level("WARNING"):
        assert not fly_options(fly_args("--controller", "pid"), MISSION).delay_compensation
    assert "delay compensation off" in caplog.text and "xy_vel_d" in caplog.text, caplog.text
    assert not fly_options(fly_args("--controller", "pid", "--no-delay-compensation"), MISSION).delay_compensation
    assert fly_options(fly_args("--controller", "ansts"), MISSION).delay_compensation


def test_pid_without_d_term_is_stable_under_compensation():
    res = simulate(NO_D, controller="pid", delay_ms=20.0, predict_horizon_s=0.02)
    assert np.all(np.isfinite(res.log))
    v = controller_metrics(traces_from_result(res), (45.0,), NO_D.disturbance.onset_s, 0.02, NO_D.duration_s)[
        "vehicles"
    ]
    for name in ("leader", "f1", "f2"):  # measured 6.8 / 5.6 / 5.6 cm; diverging would be metres
        assert v[name]["max_xy_error_after_disturbance_m"] <= 0.1, (name, v[name])
