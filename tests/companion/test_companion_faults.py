"""`formation fly` under faults, end to end in child processes with a memory cap: a lossy, slow link, the
SITL process killed or stopped mid-flight.  Every ending leaves metrics.json (finite or null values) and
no vehicle flown by the companion in the air."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from companion_helpers import PAPER, hover_toml, read_tlog, received
from pymavlink.dialects.v20 import common as mavlink

from autopilot.companion.targets import free_port_block
from link import COMPANION

MEMORY_CAP_BYTES = 1_500_000_000  # a planner sized by a diverged number dies here instead of taking the machine
PEAK_RSS_BOUND_KB = 1_000_000
QUADS = ("leader", "f1", "f2")
LAND_MAIN, LAND_SUB = 4, 6  # PX4 AUTO.LAND
POLL_S = 0.1
CAPPED = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, ({cap}, {cap})); "
          "from autopilot.cli import main; sys.exit(main(sys.argv[1:]))")


def capped_command(*args: str) -> list[str]:
    """``formation ARGS`` in a child interpreter whose address space is capped."""
    return [sys.executable, "-c", CAPPED.format(cap=MEMORY_CAP_BYTES), *args]


def wait_with_rusage(process: subprocess.Popen[bytes], timeout_s: float) -> tuple[int, int]:
    """The child's exit status and peak RSS (kB), killing it after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        pid, status, usage = os.wait4(process.pid, os.WNOHANG)
        if pid:
            process.returncode = os.waitstatus_to_exitcode(status)
            return process.returncode, usage.ru_maxrss
        if time.monotonic() > deadline:
            process.kill()
            _, status, usage = os.wait4(process.pid, 0)
            pytest.fail(f"timed out after {timeout_s:g} s (peak RSS {usage.ru_maxrss} kB)")
        time.sleep(POLL_S)  # polling a child process's exit (no event to wait on)


def strict_json(path: Path) -> dict:
    """metrics.json, refusing NaN and infinities."""
    def refuse(constant: str) -> None:
        raise AssertionError(f"{path}: {constant} in metrics.json")

    return json.loads(path.read_text(), parse_constant=refuse)


def numbers(value) -> list[float]:
    if isinstance(value, dict):
        return [x for v in value.values() for x in numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in numbers(v)]
    return [float(value)] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def landed_or_landing(tlog: Path) -> bool:
    """The vehicle reported itself on the ground at the end, or accepted AUTO.LAND after its last OFFBOARD."""
    messages = read_tlog(tlog)
    states = received(messages, "EXTENDED_SYS_STATE")
    if states and states[-1].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
        return True
    ours = COMPANION.system_id
    lands = [m._timestamp for m in messages if m.get_type() == "COMMAND_LONG" and m.get_srcSystem() == ours
             and m.command == mavlink.MAV_CMD_DO_SET_MODE and round(m.param2) == LAND_MAIN
             and round(m.param3) == LAND_SUB]
    acks = [m for m in received(messages, "COMMAND_ACK") if m.command == mavlink.MAV_CMD_DO_SET_MODE
            and m.result == mavlink.MAV_RESULT_ACCEPTED and lands and m._timestamp >= lands[0]]
    return bool(acks)


@pytest.mark.timeout(240)
@pytest.mark.parametrize(("latency_ms", "loss"), [(50, 0.1), (100, 0.2)])
def test_a_slow_lossy_link_completes_within_10_cm_or_aborts_and_lands(tmp_path, latency_ms, loss) -> None:
    out = tmp_path / "out"
    process = subprocess.Popen(capped_command("fly", str(PAPER), "--gains", "tuned", "--lockstep", "--no-plots",
                                              "--link-latency-ms", str(latency_ms), "--link-loss", str(loss),
                                              "--out", str(out)),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    status, peak_kb = wait_with_rusage(process, 200.0)
    assert peak_kb < PEAK_RSS_BOUND_KB
    doc = strict_json(out / "metrics.json")  # written either way
    vehicles = doc["results"].get("ansts", {}).get("vehicles", {})  # none when it aborted before the mission
    if status == 0:
        assert doc["outcome"] == "completed"
        assert all(vehicles[name]["max_xy_error_after_disturbance_m"] <= 0.10 for name in QUADS)
    else:
        assert status == 1 and doc["outcome"].startswith("aborted: "), doc["outcome"]
        assert all(landed_or_landing(out / f"{name}.tlog") for name in QUADS)
    assert all(abs(x) < 1e4 for x in numbers(doc["results"]))  # no diverged figure: only the valid windows


def hover_file(tmp_path: Path, duration_s: float) -> Path:
    path = tmp_path / "hover.toml"
    path.write_text(hover_toml(duration_s, "[safety]\nlost_land_retry_s = 15.0"))
    return path


def _mission_started(out: Path) -> bool:
    """The companion streams setpoints to the leader (it is flying: OFFBOARD accepted)."""
    tlog = out / "leader.tlog"
    return tlog.exists() and any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() != COMPANION.system_id
                                 and m.custom_mode >> 16 & 0xFF == 6 for m in read_tlog(tlog))


@pytest.mark.timeout(180)
@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_the_sitl_dying_or_stalling_mid_flight_leaves_an_honest_report(tmp_path, fault) -> None:
    mission = hover_file(tmp_path, 20.0)
    out = tmp_path / "out"
    base = free_port_block(3)
    sitl = subprocess.Popen([sys.executable, "-m", "autopilot.cli", "sitl", str(mission), "--base-port", str(base),
                             "--local-base-port", "0", "--host", "127.0.0.1", "--bind", "127.0.0.1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    connects = [f"--connect={name}=udpin://127.0.0.1:{base + i}" for i, name in enumerate(QUADS)]
    fly = subprocess.Popen(capped_command("fly", str(mission), *connects, "--no-plots", "--out", str(out)),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60.0
        while not _mission_started(out):
            assert fly.poll() is None and time.monotonic() < deadline, "the flight never started"
            time.sleep(POLL_S)  # polling the .tlog the flight writes
        time.sleep(6.0)  # into the mission (4 s approach): real time, on purpose
        if fault == "kill":
            sitl.kill()
        else:
            sitl.send_signal(signal.SIGSTOP)
            time.sleep(10.0)  # the stall being tested
            sitl.send_signal(signal.SIGCONT)
        status, peak_kb = wait_with_rusage(fly, 120.0)
    finally:
        for process in (fly, sitl):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert status == 1 and peak_kb < PEAK_RSS_BOUND_KB
    doc = strict_json(out / "metrics.json")
    assert doc["outcome"] == "ended early: leader leader lost", doc["outcome"]
    assert all(0.0 <= doc["valid_until_s"][name] <= 6.0 for name in QUADS), doc["valid_until_s"]
    assert all(abs(x) < 1e3 for x in numbers(doc["results"]))  # the envelope: nothing from after the loss
    if fault == "stop":  # the autopilots came back: the companion's LAND got through
        assert all(landed_or_landing(out / f"{name}.tlog") for name in QUADS)
