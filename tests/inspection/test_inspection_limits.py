"""Inspection missions are bounded too: park size, data files (size, nesting, counts, finite numbers).

Each case crashed (RecursionError, ValueError) or ran for minutes in `mission check` before
autopilot/inspection/limits.py; now it is one line naming the file and key, exit status 2.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from inspection_helpers import BASE_MISSION, write_mission

from autopilot.cli import main
from autopilot.inspection import limits

PARAMETRIC = "rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\npanel_width_m = 4.0\ntilt_deg = 25.0\n"
HOME = "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1\n"


def _with_geojson(name: str) -> str:
    return BASE_MISSION.replace(PARAMETRIC, f'geojson = "{name}"\n')


def _with_leader_path(name: str) -> str:
    return BASE_MISSION.replace("ground_speed_mps = 3.0", f'ground_speed_mps = 3.0\nleader_path_file = "{name}"')


def _feature(k: int) -> dict:
    lon, lat = 8.5456 + 1e-4 * k, 47.3978
    ring = [[lon, lat], [lon + 2e-5, lat], [lon + 2e-5, lat + 3e-4], [lon, lat + 3e-4], [lon, lat]]
    return {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]}}


FILES = {
    "deep.geojson": "[" * 100_000 + "]" * 100_000,
    "huge.geojson": " " * (limits.MAX_DATA_FILE_BYTES + 1),
    "many.geojson": json.dumps({"type": "FeatureCollection", "features": [_feature(k) for k in range(1001)]}),
    "nan.waypoints": "QGC WPL 110\n" + HOME + "1\t0\t3\tnan\t0\t0\t0\t0\t47.3978\t8.5456\t10\t1\n",
    "big.plan": json.dumps({"fileType": "Plan", "mission": {"plannedHomePosition": [47.3, 8.5, 10**400],
                                                            "items": []}}),
    "many.waypoints": "QGC WPL 110\n" + HOME + "".join(
        f"{i}\t0\t3\t16\t0\t0\t0\t0\t47.3978\t8.5456\t10\t1\n" for i in range(1, 1100)),
}

CASES = [
    ("rows-1e5", BASE_MISSION.replace("rows = 4", "rows = 100000"), ["inspection.park.rows: expected a value <= 1000"]),
    ("geojson-deep", _with_geojson("deep.geojson"), ["inspection.park.geojson:", "JSON nested too deeply"]),
    ("geojson-huge", _with_geojson("huge.geojson"), ["inspection.park.geojson:", "more than the limit of 8388608"]),
    ("geojson-features", _with_geojson("many.geojson"), ["1001 features, more than the limit of 1000"]),
    ("wpl-nan", _with_leader_path("nan.waypoints"), ["nan.waypoints:3: expected finite numbers"]),
    ("plan-huge-number", _with_leader_path("big.plan"), ["mission.plannedHomePosition[2]: expected a finite number"]),
    ("wpl-waypoints", _with_leader_path("many.waypoints"), ["1099 waypoints, more than the limit of 1000"]),
]


@pytest.mark.parametrize("text, fragments", [(t, f) for _, t, f in CASES], ids=[c[0] for c in CASES])
def test_an_oversized_inspection_mission_is_a_one_line_error(tmp_path: Path, capsys, text: str,
                                                             fragments: list[str]) -> None:
    for name, content in FILES.items():
        (tmp_path / name).write_text(content)
    path = write_mission(tmp_path, text)
    t0 = time.perf_counter()
    assert main(["mission", "check", str(path)]) == 2
    assert time.perf_counter() - t0 < 10.0
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in captured.err + captured.out
    assert "\n" not in err and str(path) in err, err
    for fragment in fragments:
        assert fragment in err, err
