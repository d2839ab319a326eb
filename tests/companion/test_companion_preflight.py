"""`formation fly --preflight`: every item passes on the bundled SITL; a bad parameter and a silent
vehicle fail with their item named and a fix; nothing is armed."""

from __future__ import annotations

import asyncio
import dataclasses

import pytest

from autopilot.cli import main
from autopilot.companion.clock import RealTimeClock
from autopilot.companion.preflight import mygcs_item, render, run_preflight
from autopilot.companion.runner import Companion, Target
from autopilot.companion.targets import LOOPBACK, free_port_block
from link import open_connection
from tests.companion.companion_helpers import PAPER, TUNED, hover_mission, lockstep_flight

pytestmark = pytest.mark.timeout(120)


def test_the_bundled_sitl_passes_every_item(tmp_path, capsys) -> None:
    code = main(["fly", str(PAPER), "--gains", "tuned", "--lockstep", "--preflight", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "✘" not in out
    for item in ("heartbeat", "COM_OF_LOSS_T", "MPC_THR_HOVER", "estimator", "battery", "rate ATTITUDE",
                 "round trip", "at start", "approach"):
        assert item in out
    assert "passed" in out and "not ready" not in out


@pytest.mark.asyncio
async def test_com_of_loss_t_zero_fails_with_its_fix(tmp_path) -> None:
    mission = hover_mission()
    async with asyncio.timeout(60), lockstep_flight(mission, tmp_path) as (companion, sitl):
        assert sitl.server.vehicles[1].firmware.params.set("COM_OF_LOSS_T", 0.0)
        items = await run_preflight(companion)
    failed = [i for i in items if not i.ok]
    assert [(i.vehicle, i.name) for i in failed] == [("f1", "COM_OF_LOSS_T"), ("", "start geometry")], render(items)
    assert failed[0].fix == "param set COM_OF_LOSS_T 0.5"
    assert "param set COM_OF_LOSS_T 0.5" in "\n".join(render(items))
    assert all(c.vehicle is not None and c.vehicle.armed is False for c in companion.crafts)


@pytest.mark.asyncio
async def test_a_vehicle_that_never_sends_a_heartbeat_fails_identity(tmp_path) -> None:
    mission = hover_mission()
    base = free_port_block(1)
    connection = await open_connection(f"udpin://{LOOPBACK}:{base}")
    try:
        targets = [Target(v.name, connection, i + 1) for i, v in enumerate(mission.vehicles)]
        options = dataclasses.replace(TUNED, connect_timeout_s=0.5)
        async with asyncio.timeout(20):
            items = await run_preflight(Companion(mission, targets, RealTimeClock(), options))
    finally:
        await connection.close()
    assert items and all(not i.ok and i.name == "heartbeat" for i in items)
    assert "no autopilot HEARTBEAT from system 1" in items[0].detail
    assert "within 0.5 s" in items[0].detail
    lines = render(items)
    assert lines[0].startswith("✘ leader") and "fix:" in lines[0]
    assert "not ready to fly" in lines[-1]


def test_the_cli_exits_1_when_no_vehicle_answers(tmp_path, capsys) -> None:
    base = free_port_block(4)
    names = ("leader", "f1", "f2", "ugv")
    connect = [f"--connect={name}=udpin://{LOOPBACK}:{base + i}" for i, name in enumerate(names)]
    code = main(["fly", str(PAPER), "--gains", "tuned", "--preflight", "--out", str(tmp_path), *connect])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "✘ leader" in out and "no autopilot HEARTBEAT" in out and "fix:" in out


def test_ardupilot_sysid_mygcs_must_be_the_companion_when_the_gcs_failsafe_is_on() -> None:
    assert mygcs_item("leader", 0, 255, 200) is None  # FS_GCS_ENABLE off: nothing watched, nothing to check
    assert mygcs_item("leader", 1, 200, 200) == mygcs_item("leader", 1, 200.0, 200)
    ok = mygcs_item("leader", 1, 200, 200)
    assert ok is not None and ok.ok and ok.fix == ""
    bad = mygcs_item("leader", 5, 255, 200)
    assert bad is not None and not bad.ok and bad.name == "SYSID_MYGCS"
    assert bad.fix == "param set SYSID_MYGCS 200"
    line = render([bad])[0]
    assert line.startswith("✘ leader") and "255" in line and "→ fix: param set SYSID_MYGCS 200" in line
    silent = mygcs_item("leader", 1, None, 42)
    assert silent is not None and not silent.ok and silent.fix == "param set SYSID_MYGCS 42"
