"""The real-time bundled SITL in its own process: flies, is gone after every ending, start failures are one line.

Real time is not repeatable: the bounds are loose (a hover) and only what every run must show is asserted.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import companion_helpers as helpers
import pytest
from companion_helpers import LAND, OFFBOARD_MAIN_MODE, TUNED, hover_mission, mode_requests, read_tlog, received
from pymavlink.dialects.v20 import common as mavlink

from autopilot.cli import main
from autopilot.companion import sitl_process
from autopilot.companion.bundled import bundled_vehicles
from autopilot.companion.sitl_process import SitlProcessError, start_sitl_process
from autopilot.run_report import run_metrics
from sitl.clock import RealTime
from sitl.config import parse_vehicle_spec
from sitl.server import Ports, SitlConfig

pytestmark = pytest.mark.timeout(180)

QUADS = ("leader", "f1", "f2")
POLL_S = 0.1
HOVER_TOML = helpers.hover_toml(6.0)


def gone(pid: int) -> bool:
    """No process ``pid`` (or only its zombie, which its parent reaps)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


@pytest.mark.asyncio
async def test_a_hover_at_speedup_2_flies_with_the_sitl_in_its_own_process(tmp_path) -> None:
    mission = helpers.with_duration(hover_mission(), 6.0)
    async with asyncio.timeout(150):
        async with bundled_vehicles(mission, gains="tuned", rate_hz=100.0, out_dir=tmp_path, speedup=2.0) as sitl:
            assert sitl.process is not None and sitl.server is None
            pid = sitl.process.pid
            assert pid != os.getpid() and not gone(pid)
            companion = sitl.companion(mission, TUNED)
            result = await companion.fly()
        assert gone(pid)
    assert result.outcome == "completed", result.events
    assert result.traces[0].t[-1] == pytest.approx(6.0, abs=0.05)
    events = companion.result().events  # the SITL's figures are added when it stops
    assert any(e.startswith(f"bundled SITL process (pid {pid}): x2 real time") for e in events), events
    metrics = run_metrics(mission, result.traces)
    for name in QUADS:
        rms = metrics["vehicles"][name]["rms_error_m"]
        assert rms["x"] < 0.05 and rms["y"] < 0.05, (name, rms)


@pytest.mark.asyncio
async def test_the_sitl_process_is_gone_after_an_exception_in_the_flight(tmp_path) -> None:
    mission = helpers.with_duration(hover_mission(), 6.0)
    with pytest.raises(RuntimeError, match="boom"):
        async with asyncio.timeout(120):
            async with bundled_vehicles(mission, gains="tuned", rate_hz=100.0, out_dir=tmp_path, speedup=2.0) as sitl:
                assert sitl.process is not None
                pid = sitl.process.pid
                raise RuntimeError("boom")
    assert gone(pid)


@pytest.mark.asyncio
async def test_a_sitl_that_dies_mid_flight_ends_the_flight_with_one_line(tmp_path) -> None:
    mission = helpers.with_duration(hover_mission(), 30.0)
    async with asyncio.timeout(150):
        async with bundled_vehicles(mission, gains="tuned", rate_hz=100.0, out_dir=tmp_path, speedup=2.0) as sitl:
            assert sitl.process is not None
            companion = sitl.companion(mission, TUNED)
            flight = asyncio.create_task(companion.fly())
            await companion.wait_until(lambda: (companion.mission_time or 0.0) > 1.0, 60.0, "the mission")
            os.kill(sitl.process.pid, signal.SIGKILL)
            with pytest.raises(SitlProcessError, match=r"bundled SITL process \(pid \d+\) exited with code -9"):
                await flight


@pytest.mark.asyncio
async def test_a_sitl_that_cannot_start_is_one_line_and_leaves_nothing(tmp_path) -> None:
    config = SitlConfig(clock=RealTime(2.0), tick_s=0.0015, ports=Ports(remote_base=0, local_base=0))  # no such tick
    async with asyncio.timeout(120):
        with pytest.raises(SitlProcessError) as raised:
            await start_sitl_process([parse_vehicle_spec("quad:a")], config)
    message = str(raised.value)
    assert message.startswith("the bundled SITL process did not start: ValueError: the tick must be a positive")
    assert "\n" not in message
    assert not [pid for pid in children(os.getpid()) if not gone(pid)]


def test_fly_whose_sitl_cannot_start_exits_1_with_a_report(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(sitl_process.sys, "executable", "/bin/false")  # the child exits at once, code 1
    mission = tmp_path / "hover.toml"
    mission.write_text(HOVER_TOML)
    out = tmp_path / "out"
    assert main(["fly", str(mission), "--speedup", "2", "--no-plots", "--out", str(out)]) == 1
    printed = capsys.readouterr()
    assert "formation fly: the bundled SITL process did not start: it exited with code 1" in printed.err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["outcome"] == "aborted: nothing was flown"


def _engaged(tlog: Path) -> bool:
    if not tlog.exists():
        return False
    messages = read_tlog(tlog)
    requests = mode_requests(messages, OFFBOARD_MAIN_MODE)
    return bool(requests) and any(m.command == mavlink.MAV_CMD_DO_SET_MODE and m._timestamp >= requests[0]._timestamp
                                  for m in received(messages, "COMMAND_ACK"))


def test_ctrl_c_in_a_terminal_lands_every_vehicle_and_leaves_no_sitl_process(tmp_path) -> None:
    """SIGINT to the whole process group (as a terminal's Ctrl-C): the SITL ignores it, the companion lands."""
    mission = tmp_path / "hover.toml"
    mission.write_text(helpers.hover_toml(60.0))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "autopilot.cli", "fly", str(mission), "--speedup", "2", "--no-plots",
               "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    sitl_pids: set[int] = set()
    try:
        deadline = time.monotonic() + 120.0
        while not all(_engaged(out / f"{name}.tlog") for name in QUADS):
            assert process.poll() is None and time.monotonic() < deadline, "the vehicles never engaged"
            sitl_pids.update(children(process.pid))
            time.sleep(POLL_S)  # polling the .tlog files the flight writes
        sitl_pids.update(children(process.pid))
        assert sitl_pids, "no SITL child process"
        os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=90)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 130, stderr.decode()
    screen = stderr.decode()
    for name in QUADS:
        assert f"{name}: AUTO.LAND sent, accepted" in screen, screen
        messages = read_tlog(out / f"{name}.tlog")
        engaged = mode_requests(messages, OFFBOARD_MAIN_MODE)[0]._timestamp
        assert [m for m in mode_requests(messages, LAND) if m._timestamp > engaged], f"{name} was not told to land"
    assert all(gone(pid) for pid in sitl_pids), sitl_pids
