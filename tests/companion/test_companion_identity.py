"""`formation fly --identity`: the companion speaks as a companion computer (200:191, ONBOARD_CONTROLLER) by
default, as any given identity otherwise, and the bundled SITL obeys it; a bad identity is one line and exit 2."""

from __future__ import annotations

import contextlib
import io
import json

import pytest
from companion_helpers import read_tlog, short_paper_mission

from autopilot.cli import main
from autopilot.companion.options import parse_identity
from link import COMPANION, QGC, Identity, mavlink

pytestmark = pytest.mark.timeout(180)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("200", COMPANION),
        ("42", Identity(42, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)),
        ("42:195", Identity(42, 195, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)),
        ("255:190:gcs", QGC),
        (" 7:191:onboard ", Identity(7, 191, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)),
    ],
)
def test_identities_parse(text: str, expected: Identity) -> None:
    assert parse_identity(text) == expected


@pytest.mark.parametrize("text", ["", "0", "256", "1:256", "1:191:plane", "a", "1:2:gcs:4", "1.5"])
def test_bad_identities_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="SYSID"):
        parse_identity(text)


def test_a_bad_identity_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    status = main(
        ["fly", str(short_paper_mission(tmp_path)), "--lockstep", "--identity", "300", "--out", str(tmp_path / "out")]
    )
    assert status == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--identity" in err and "300" in err


@pytest.mark.parametrize(
    ("flags", "ids"),
    [
        ([], (200, 191, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)),
        (["--identity", "77:195"], (77, 195, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)),
    ],
)
def test_the_companion_flies_as_its_identity_and_the_bundled_sitl_obeys_it(tmp_path, flags, ids) -> None:
    out = tmp_path / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(
            [
                "fly",
                str(short_paper_mission(tmp_path)),
                "--gains",
                "tuned",
                "--lockstep",
                "--no-plots",
                "--out",
                str(out),
                *flags,
            ]
        )
    assert status == 0, printed.getvalue()
    assert json.loads((out / "metrics.json").read_text())["outcome"] == "completed"
    messages = read_tlog(out / "leader.tlog")
    ours = [m for m in messages if m.get_srcSystem() != 1]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in ours} == {ids[:2]}
    assert {m.type for m in ours if m.get_type() == "HEARTBEAT"} == {ids[2]}
    assert any(m.get_type() == "COMMAND_ACK" and m.target_system == ids[0] for m in messages)  # obeyed, answered
