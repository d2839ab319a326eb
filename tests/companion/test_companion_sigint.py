"""Ctrl-C on `formation fly`: every vehicle is commanded to land (the rover to hold) before the exit (130);
the screen says, per vehicle, what was commanded and what came back; metrics.json is written, and the
.tlog count printed is of the files this run wrote (not of every .tlog in the folder)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from companion_helpers import LAND, LOITER, OFFBOARD_MAIN_MODE, mode_requests, read_tlog, received, short_paper_mission
from pymavlink.dialects.v20 import common as mavlink

pytestmark = pytest.mark.timeout(120)

POLL_S = 0.1


def _engaged(tlog: Path) -> bool:
    """The vehicle of ``tlog`` accepted OFFBOARD (the companion flies it)."""
    if not tlog.exists():
        return False
    messages = read_tlog(tlog)
    requests = mode_requests(messages, OFFBOARD_MAIN_MODE)
    return bool(requests) and any(m.command == mavlink.MAV_CMD_DO_SET_MODE and m._timestamp >= requests[0]._timestamp
                                  for m in received(messages, "COMMAND_ACK"))


def test_ctrl_c_lands_every_vehicle(tmp_path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "earlier-run.tlog").write_bytes(b"")  # a .tlog this run did not write: not counted
    command = [sys.executable, "-m", "autopilot.cli", "fly", str(short_paper_mission(tmp_path, duration_s=60.0)),
               "--gains", "tuned", "--lockstep", "--no-plots", "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while not all(_engaged(out / f"{name}.tlog") for name in ("leader", "ugv")):
            assert process.poll() is None and time.monotonic() < deadline, "the vehicles never engaged"
            time.sleep(POLL_S)  # polling the .tlog files the flight writes
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, stderr.decode()
    doc = json.loads((out / "metrics.json").read_text())  # the report is written after Ctrl-C too
    assert doc["outcome"].startswith("interrupted at t = ")
    screen = stderr.decode()
    for name, mode in (("leader", "AUTO.LAND"), ("f1", "AUTO.LAND"), ("f2", "AUTO.LAND"), ("ugv", "AUTO.LOITER")):
        line = f"{name}: {mode} sent, accepted"
        assert line in screen, screen
        assert f"abort: {line}" in doc["events"]
    assert screen.index("interrupted") < screen.index("leader: AUTO.LAND sent")  # before the report
    printed = re.sub(r"\s+", " ", stdout.decode())
    assert re.search(r"metrics\.json and 4 \.tlog files", printed), printed
    for name, mode in (("leader", LAND), ("f1", LAND), ("f2", LAND), ("ugv", LOITER)):
        messages = read_tlog(out / f"{name}.tlog")
        engaged = mode_requests(messages, OFFBOARD_MAIN_MODE)[0]._timestamp
        requests = [m for m in mode_requests(messages, mode) if m._timestamp > engaged]
        assert requests, f"{name} was not commanded to {mode}"
        acks = [m for m in received(messages, "COMMAND_ACK")
                if m.command == mavlink.MAV_CMD_DO_SET_MODE and m._timestamp >= requests[0]._timestamp]
        assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
