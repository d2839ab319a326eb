"""`formation fly --signing-key`: the companion and the bundled SITL sign everything and fly as unsigned;
key-file errors are one line and exit 2."""

from __future__ import annotations

import contextlib
import io
import json

import pytest
from companion_helpers import read_tlog, short_paper_mission

from autopilot.cli import main
from link import COMPANION

pytestmark = pytest.mark.timeout(180)

TABLE4_ANSTS = {"leader": (0.005, 0.01), "f1": (0.01, 0.02), "f2": (0.01, 0.02)}  # as test_companion_fly_cli


def test_a_signed_short_flight_meets_table_4(tmp_path, monkeypatch) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("a passphrase\n")
    monkeypatch.setenv("MAVFORMATION_SIGNING_KEY_FILE", str(key_file))  # the variable; the option below wins
    explicit = tmp_path / "explicit"
    explicit.write_text("ab" * 32)
    out = tmp_path / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(["fly", str(short_paper_mission(tmp_path)), "--gains", "tuned", "--lockstep", "--no-plots",
                       "--signing-key", str(explicit), "--out", str(out)])
    assert status == 0, printed.getvalue()
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["outcome"] == "completed"
    for name, (bound_x, bound_y) in TABLE4_ANSTS.items():
        vehicle = doc["results"]["ansts"]["vehicles"][name]
        error = vehicle["abs_error_at"]["10.0"]
        assert error["x"] <= bound_x and error["y"] <= bound_y, (name, error)
        assert vehicle["max_xy_error_after_disturbance_m"] < 0.02
    messages = read_tlog(out / "leader.tlog")
    assert len(messages) > 1000 and all(m.get_msgbuf()[2] & 1 for m in messages)  # both directions signed
    assert {m.get_srcSystem() for m in messages} == {1, COMPANION.system_id}


@pytest.mark.parametrize(("content", "expected"), [(None, "cannot read"), ("  \n", "is empty")])
def test_a_bad_key_file_is_one_line_and_exit_2(tmp_path, capsys, content, expected) -> None:
    key_file = tmp_path / "key"
    if content is not None:
        key_file.write_text(content)
    status = main(["fly", str(short_paper_mission(tmp_path)), "--lockstep", "--signing-key", str(key_file),
                   "--out", str(tmp_path / "out")])
    assert status == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--signing-key" in err and expected in err and str(key_file) in err


def test_the_key_file_variable_is_read(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("MAVFORMATION_SIGNING_KEY_FILE", str(tmp_path / "missing"))
    assert main(["fly", str(short_paper_mission(tmp_path)), "--lockstep", "--out", str(tmp_path / "out")]) == 2
    assert "missing" in capsys.readouterr().err
