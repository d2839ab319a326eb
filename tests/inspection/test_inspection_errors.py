"""Invalid missions: `formation mission check` prints one line naming the file and key, exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from inspection_helpers import BASE_MISSION, write_mission

from autopilot.cli import main

ROWS_LINE = BASE_MISSION.splitlines().index("rows = 4") + 1

# (id, mission text, expected fragments of the message after the file name)
CASES = [
    ("bad-toml", BASE_MISSION.replace("rows = 4", "rows = = 4"), ["invalid TOML", f"(at line {ROWS_LINE}, column 8)"]),
    ("empty-file", "", ["the file is empty"]),
    ("unknown-key", BASE_MISSION.replace("fov_deg", "fov"), ["inspection.camera.fov: unknown key"]),
    ("wrong-type", BASE_MISSION.replace("height_above_panels_m = 8.0", 'height_above_panels_m = "high"'),
     ["inspection.height_above_panels_m: expected a number"]),
    ("missing-section", BASE_MISSION.replace("[inspection.geofence]", "[inspection.fence]"),
     ["inspection.fence: unknown key"]),
    ("rows-overlap", BASE_MISSION.replace("row_pitch_m = 6.0", "row_pitch_m = 3.0"),
     ["inspection.park.row_pitch_m", "overlap"]),
    ("park-twice", BASE_MISSION.replace("tilt_deg = 25.0", 'tilt_deg = 25.0\ngeojson = "rows.geojson"'),
     ["inspection.park: give exactly one of", "rows and geojson"]),
    ("bow-tie-row", BASE_MISSION.replace(
        "rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\npanel_width_m = 4.0\ntilt_deg = 25.0\n",
        "[[inspection.park.polygons]]\nlatlon = [[47.3978, 8.5456], [47.3980, 8.5456], [47.3978, 8.5457], "
        "[47.3980, 8.5457]]\n"), ["inspection.park.polygons[0]: invalid polygon", "Self-intersection"]),
    ("separation", BASE_MISSION.replace("ground_speed_mps = 3.0", "ground_speed_mps = 3.0\nmin_separation_m = 8.0"),
     ["inspection.min_separation_m: lead and wing come within 7.21 m"]),
    ("geofence", BASE_MISSION.replace("[90.0, -40.0], [90.0, 70.0]", "[40.0, -40.0], [40.0, 70.0]"),
     ["inspection.geofence:", "planned path leaves the fence"]),
    ("ceiling", BASE_MISSION.replace("max_altitude_m = 30.0", "max_altitude_m = 9.0"),
     ["inspection.geofence.max_altitude_m:", "altitude reaches 10.0 m"]),
    ("speed-limit", BASE_MISSION.replace("ground_speed_mps = 3.0", "ground_speed_mps = 8.0"),
     ["inspection.ground_speed_mps: 8 m/s exceeds inspection.limits.quad_speed_mps = 5"]),
    ("airframe-accel", BASE_MISSION.replace("[[inspection.trenches]]", "[inspection.limits]\nquad_accel_mps2 = 20.0\n\n"
                                            "[[inspection.trenches]]"),
     ["inspection.limits.quad_accel_mps2", "airframe"]),
    ("rover-limit", BASE_MISSION + "\n[ugv]\nspeed_max = 0.5\n",
     ["inspection.limits.rover_speed_mps", "ugv.speed_max"]),
    ("side-overlap", BASE_MISSION.replace("height_above_panels_m = 8.0", "height_above_panels_m = 4.5"),
     ["inspection.camera.side_overlap", "fly at least 5.36 m above the panels"]),
    ("clearance", BASE_MISSION.replace("height_above_panels_m = 8.0", "height_above_panels_m = 1.0").replace(
        "fov_deg = [70.0, 55.0]", "footprint_m = [8.0, 6.0]"),
     ["inspection.height_above_panels_m: lead flies 1.00 m above the panel tops"]),
    ("camera-both", BASE_MISSION.replace("fov_deg = [70.0, 55.0]", "fov_deg = [70.0, 55.0]\nfootprint_m = [8.0, 6.0]"),
     ["inspection.camera: give exactly one of fov_deg or footprint_m"]),
    ("fov-range", BASE_MISSION.replace("fov_deg = [70.0, 55.0]", "fov_deg = [190.0, 55.0]"),
     ["inspection.camera.fov_deg: expected a value < 180"]),
    ("follower-offset", BASE_MISSION.replace('follow = "lead"', 'follow = "lead"\noffset_m = [-2.0, 3.0, 0.0]'),
     ["vehicles[1].offset_m: derived from [inspection.formation]"]),
    ("two-rovers-one-trench", BASE_MISSION + '\n[[vehicles]]\nname = "ugv2"\ntype = "rover"\n',
     ["vehicles[3]: rover 'ugv2' has no trench"]),
    ("no-leader", BASE_MISSION.replace('name = "lead"\ntype = "quad"', 'name = "lead"\ntype = "rover"'),
     ["vehicles: an inspection mission needs one quad without 'follow'"]),
    ("two-leaders", BASE_MISSION.replace('follow = "lead"\n', ''),
     ["vehicles[1].follow: in an inspection mission every other quad follows the leader 'lead', got None"]),
    ("trajectory-section", BASE_MISSION + '\n[trajectory]\nkind = "hover"\n', ["trajectory: an inspection mission"]),
    ("short-duration", 'duration_s = 10.0\n' + BASE_MISSION, ["duration_s: 10 s ends before the plan"]),
    ("geojson-missing", BASE_MISSION.replace(
        "rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\npanel_width_m = 4.0\ntilt_deg = 25.0\n",
        'geojson = "nowhere.geojson"\n'), ["inspection.park.geojson: no such file"]),
    ("leader-path-missing", BASE_MISSION.replace("ground_speed_mps = 3.0", 'ground_speed_mps = 3.0\n'
                                                 'leader_path_file = "lead.plan"'),
     ["inspection.leader_path_file: no such file"]),
]


def _check_one_line_error(capsys, argv: list[str], fragments: list[str], file_name: str) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in captured.err + captured.out
    assert "\n" not in err, err
    assert err.startswith("formation mission: error: "), err
    assert file_name in err, err
    for fragment in fragments:
        assert fragment in err, err
    return err


@pytest.mark.parametrize("text, fragments", [(t, f) for _, t, f in CASES], ids=[c[0] for c in CASES])
def test_invalid_mission(tmp_path: Path, capsys, text: str, fragments: list[str]):
    path = write_mission(tmp_path, text)
    _check_one_line_error(capsys, ["mission", "check", str(path)], fragments, str(path))


def test_cases_are_distinct():
    assert len({c[0] for c in CASES}) == len(CASES) >= 10
    assert len({c[1] for c in CASES}) == len(CASES)


def test_missing_file(tmp_path: Path, capsys):
    path = tmp_path / "absent.toml"
    _check_one_line_error(capsys, ["mission", "check", str(path)], ["no such mission file"], str(path))


def test_directory_instead_of_file(tmp_path: Path, capsys):
    _check_one_line_error(capsys, ["mission", "plan", str(tmp_path), "--out", str(tmp_path / "o")],
                          ["is a directory"], str(tmp_path))


def test_plan_needs_inspection(tmp_path: Path, capsys):
    from inspection_helpers import MISSIONS

    path = MISSIONS / "paper-spiral.toml"
    _check_one_line_error(capsys, ["mission", "plan", str(path), "--out", str(tmp_path)],
                          ["inspection: `mission plan` needs an [inspection] section"], str(path))


def test_bad_geojson(tmp_path: Path, capsys):
    (tmp_path / "rows.geojson").write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", '
                                           '"geometry": {"type": "Point", "coordinates": [8.5, 47.3]}}]}')
    text = BASE_MISSION.replace("rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\n"
                                "panel_width_m = 4.0\ntilt_deg = 25.0\n",
                                'geojson = "rows.geojson"\n')
    path = write_mission(tmp_path, text)
    _check_one_line_error(capsys, ["mission", "check", str(path)],
                          ["features[0]: expected a Polygon or MultiPolygon geometry, got 'Point'"], str(path))


def test_bad_wpl_line(tmp_path: Path, capsys):
    (tmp_path / "lead.waypoints").write_text("QGC WPL 110\n"
                                             "0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n"
                                             "1\t0\t3\t16\t0\n")
    text = BASE_MISSION.replace("ground_speed_mps = 3.0", 'ground_speed_mps = 3.0\nleader_path_file = "lead.waypoints"')
    path = write_mission(tmp_path, text)
    _check_one_line_error(capsys, ["mission", "check", str(path)],
                          ["inspection.leader_path_file:", "lead.waypoints:3: expected 12 fields"], str(path))


def test_coverage_too_low(tmp_path: Path, capsys):
    # A leader path over row 1 only: the footprints reach rows 1-3, row 4 is missed.
    (tmp_path / "lead.waypoints").write_text(
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1\n"
        "1\t0\t3\t16\t0\t0\t0\t0\t47.39765\t8.545594\t10\t1\n"
        "2\t0\t3\t16\t0\t0\t0\t0\t47.39810\t8.545594\t10\t1\n")
    text = BASE_MISSION.replace("ground_speed_mps = 3.0", 'ground_speed_mps = 3.0\nleader_path_file = "lead.waypoints"')
    path = write_mission(tmp_path, text.replace('name = "south"', 'name = "south"\nspeed_mps = 0.8'))
    _check_one_line_error(capsys, ["mission", "check", str(path)],
                          ["inspection.min_coverage: the planned footprints image", "row 4: 0.0%"], str(path))
