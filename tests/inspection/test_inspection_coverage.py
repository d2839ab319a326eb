"""Coverage of swept footprints, and the lawnmower putting one quad over each row of a pass."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from inspection_helpers import BASE_MISSION, MISSIONS, write_mission

from autopilot.inspection.checks import nominal_references
from autopilot.inspection.coverage import Camera, footprint_corners, track_coverage
from autopilot.inspection.geodesy import LocalFrame
from autopilot.inspection.park import build_park
from autopilot.inspection.schema import GeodeticOrigin, ParkConfig
from autopilot.mission import load_mission

FRAME = LocalFrame(GeodeticOrigin(47.0, 8.0, 400.0))


def _one_row_park():
    cfg = ParkConfig(rows=1, row_length_m=20.0, row_pitch_m=5.0, panel_width_m=3.0, panel_height_m=2.0)
    return build_park(cfg, FRAME, Path("."))


def test_footprint_from_field_of_view():
    camera = Camera(fov_rad=(math.radians(90.0), math.radians(60.0)), footprint_m=None)
    across, along = camera.footprint(np.array([10.0, -1.0]))
    np.testing.assert_allclose(across, [20.0, 0.0])
    np.testing.assert_allclose(along, [2 * 10 * math.tan(math.radians(30.0)), 0.0])


def test_footprint_corners_turn_with_yaw():
    camera = Camera(fov_rad=None, footprint_m=(4.0, 2.0))
    corners = footprint_corners(np.array([[0.0, 0.0, -10.0]]), np.array([math.pi / 2]), camera, -2.0)[0]
    # Heading east: 2 m long along east, 4 m wide along north.
    np.testing.assert_allclose(np.ptp(corners, axis=0), [4.0, 2.0], atol=1e-12)


def test_gap_at_the_row_end():
    park = _one_row_park()
    camera = Camera(fov_rad=None, footprint_m=(6.0, 4.0))
    t = np.arange(0.0, 17.0, 0.01)
    pos = np.column_stack([-5.0 + t, np.zeros_like(t), np.full_like(t, -10.0)])  # north from -5 to 12 m
    report = track_coverage(park, camera, [(t, pos, np.zeros_like(t))])
    assert report.fraction == pytest.approx(14.0 / 20.0, abs=0.01)  # imaged up to 12 + 2 m
    (gap,) = report.gaps
    assert gap.row == 1 and gap.along_m[0] == pytest.approx(14.0, abs=0.02) and gap.along_m[1] == pytest.approx(20.0)
    assert gap.area_m2 == pytest.approx(6.0 * park.rows[0].polygon.area / 20.0, rel=0.01)
    assert report.as_json()["gaps"][0]["row"] == 1


def test_low_flight_images_nothing():
    park = _one_row_park()
    camera = Camera(fov_rad=(1.0, 1.0), footprint_m=None)
    t = np.arange(0.0, 30.0, 0.01)
    pos = np.column_stack([-5.0 + t, np.zeros_like(t), np.full_like(t, -1.0)])  # below the 2 m panel tops
    assert track_coverage(park, camera, [(t, pos, np.zeros_like(t))]).fraction == 0.0


def _cross_track_at_mid_rows(mission) -> list[np.ndarray]:
    """Cross-track positions of the quads each time the leader crosses the middle of the rows."""
    plan = mission.inspection_plan
    park = plan.park
    t = np.arange(0.0, mission.duration_s, 0.01)
    refs = nominal_references(mission, t)
    along = refs[plan.leader].pos[:, :2] @ park.along
    middle = 0.5 * sum(park.extent(park.along))
    crossings = np.nonzero(np.diff(np.sign(along - middle)) != 0)[0]
    return [np.sort([refs[q].pos[i, :2] @ park.across for q in plan.quads]) for i in crossings]


SEVEN_ROWS_V3 = (BASE_MISSION.replace("rows = 4", "rows = 7").replace('shape = "echelon"', 'shape = "v"')
                 .replace('name = "ugv"\ntype = "rover"', 'name = "wing2"\ntype = "quad"\nfollow = "lead"'))


@pytest.mark.parametrize("source, rows", [
    ("solar-small.toml", 6), ("solar-large.toml", 15), (BASE_MISSION, 4), (SEVEN_ROWS_V3, 7),
], ids=["small-v3", "large-v5", "echelon2", "seven-rows-v3"])
def test_each_pass_puts_one_quad_over_each_row(tmp_path, source, rows):
    mission = load_mission(MISSIONS / source if source.endswith(".toml") else write_mission(tmp_path, source))
    park = mission.inspection_plan.park
    centres = park.row_offsets()
    assert len(centres) == rows
    imaged = set()
    for cross in _cross_track_at_mid_rows(mission):
        hits = [int(np.argmin(np.abs(centres - c))) for c in cross]
        np.testing.assert_allclose(cross, centres[hits], atol=1e-3)  # every quad over a centreline
        assert len(set(hits)) == len(cross)  # of distinct, adjacent rows
        assert max(hits) - min(hits) == len(cross) - 1
        imaged.update(hits)
    assert imaged == set(range(rows))
