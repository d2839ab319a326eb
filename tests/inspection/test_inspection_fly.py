"""The small solar park flown over MAVLink (bundled SITL, lockstep): tracking and coverage."""

import json
from pathlib import Path

import pytest

from autopilot.cli import main

MISSION = Path(__file__).resolve().parents[2] / "missions" / "solar-small.toml"


@pytest.mark.timeout(240)
def test_small_park_flown_in_fly_mode_keeps_references_and_images_the_panels(tmp_path):
    out = tmp_path / "fly"
    assert main(["fly", str(MISSION), "--lockstep", "--out", str(out), "--no-plots"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    result = next(iter(doc["results"].values()))
    for name, v in result["vehicles"].items():
        rms = v["rms_error_m"]
        if name != "ugv":
            assert max(rms["x"], rms["y"], rms["z"]) <= 0.1, (name, rms)
    coverage = next(iter(doc["coverage"].values()))
    assert coverage["fraction"] >= 0.98, coverage["fraction"]
