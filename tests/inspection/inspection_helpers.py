"""Helpers of the inspection tests: the shipped missions and a small valid mission to edit."""

from __future__ import annotations

from pathlib import Path

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
SHIPPED = sorted(MISSIONS.glob("*.toml"))
INSPECTION_MISSIONS = [MISSIONS / "solar-small.toml", MISSIONS / "solar-large.toml"]

# A valid inspection mission (2 passes of 2 quads over 4 rows) that the invalid-mission tests edit.
BASE_MISSION = """\
name = "base"

[controller]
gains = "tuned"

[disturbance]
paper = false

[inspection]
height_above_panels_m = 8.0
ground_speed_mps = 3.0

[inspection.origin]
lat_deg = 47.397742
lon_deg = 8.545594
alt_m = 488.0

[inspection.park]
rows = 4
row_length_m = 30.0
row_pitch_m = 6.0
panel_width_m = 4.0
tilt_deg = 25.0

[inspection.camera]
fov_deg = [70.0, 55.0]

[inspection.formation]
shape = "echelon"
trail_m = 4.0

[[inspection.trenches]]
name = "south"
ned_m = [[-4.0, -4.0], [-4.0, 22.0]]

[inspection.geofence]
ned_m = [[-50.0, -40.0], [90.0, -40.0], [90.0, 70.0], [-50.0, 70.0]]
max_altitude_m = 30.0

[[vehicles]]
name = "lead"
type = "quad"

[[vehicles]]
name = "wing"
type = "quad"
follow = "lead"

[[vehicles]]
name = "ugv"
type = "rover"
"""


def write_mission(directory: Path, text: str, name: str = "mission.toml") -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path

