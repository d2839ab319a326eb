"""`formation simulate` end to end: table, metrics.json keys, plots."""

import json
import math
from pathlib import Path

from autopilot.cli import main

MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral.toml"
VEHICLE_KEYS = {"abs_error_at", "rms_error_m", "max_xy_error_after_disturbance_m", "settling_time_s",
                "thrust_total_variation_per_s", "tilt_cmd_total_variation_per_s"}


def _numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _numbers(v)
    elif isinstance(obj, float):
        yield obj


def test_simulate_all_controllers_writes_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", str(MISSION), "--controller", "all", "--rate", "100", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "ANSTS-SMC" in printed and "AST-SMC" in printed and "e_X leader @ 45.0 s" in printed
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["mission"] == "paper-spiral"
    assert set(doc["results"]) == {"ansts", "ast", "pid"}
    for result in doc["results"].values():
        assert set(result["vehicles"]) == {"leader", "f1", "f2", "ugv"}
        for v in result["vehicles"].values():
            assert set(v) >= VEHICLE_KEYS
            assert set(v["abs_error_at"]["45.0"]) == {"x", "y", "z"}
        assert "rms_offset_error_m" in result["formation"]
    assert all(math.isfinite(x) for x in _numbers(doc))
    for name in ("xy_paths", "tracking_ansts", "errors", "adaptive_estimates", "attitude_cmd", "formation"):
        png = out / f"{name}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
