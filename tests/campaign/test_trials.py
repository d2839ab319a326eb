"""The trial missions' model features: an unknown payload (plant.mass_scale) and a mass step mid-flight."""

from __future__ import annotations

import numpy as np
import pytest
from campaign_helpers import SMOKE

from autopilot.campaign.overrides import load_mission_with
from autopilot.inprocess import simulate
from sitl import kernel as K


def _run(*sets):
    return simulate(load_mission_with(SMOKE, ["disturbance.paper=false", *sets]), controller="pid").log


@pytest.mark.timeout(60)
def test_unknown_payload_and_mass_step():
    base = _run()
    heavy = _run("plant.mass_scale=1.5")
    z = K.L_POS + 2
    assert np.max(np.abs(heavy[:, 0, z] - base[:, 0, z])) > 0.01  # the plant is heavier: it sags, then recovers
    assert np.array_equal(_run("plant.mass_scale=1.0"), base)
    assert np.array_equal(_run("plant.mass_step_s=100.0", "plant.mass_step_scale=1.5"), base)  # after the end
    stepped = _run("plant.mass_step_s=2.0", "plant.mass_step_scale=1.5")
    at = 2 * 100  # the log is 100 Hz: row 200 is t = 2 s, the last state before the step acts
    assert np.array_equal(stepped[: at + 1], base[: at + 1])
    assert np.max(np.abs(stepped[at + 1 :, 0, z] - base[at + 1 :, 0, z])) > 0.005
    # a step back to the nominal mass of a heavy start: after it, the plant is the nominal one again
    back = _run("plant.mass_scale=1.5", "plant.mass_step_s=2.0", "plant.mass_step_scale=1.0")
    assert np.array_equal(back[: at + 1], heavy[: at + 1]) and not np.array_equal(back, heavy)


TRIALS = sorted(p for p in (SMOKE.parent).glob("*.toml") if "[[scenarios]]" not in p.read_text())


@pytest.mark.timeout(60)
@pytest.mark.parametrize("path", TRIALS, ids=lambda p: p.stem)
def test_trial_mission_passes_mission_check(path, capsys):
    from autopilot.cli import main

    assert main(["mission", "check", str(path)]) == 0
    assert f"{path}: ok" in capsys.readouterr().out
