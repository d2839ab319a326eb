"""MAVProxy (PyPI), ArduPilot's own GCS, drives the ArduPilot personality: `mode GUIDED`, `arm throttle`, `takeoff 5`.

MAVProxy runs as a subprocess with its console on a pipe (commands typed once it has detected the
vehicle); it picks ArduCopter's mode table from the HEARTBEAT, so `mode GUIDED` only works if the
vehicle looks like ArduCopter.
"""

from __future__ import annotations

import asyncio
import shutil
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil
from sitl_harness import LOOPBACK, free_port_block, wait_until
from test_sitl_mavproxy_mission import Console, stop

from sitl.clock import RealTime
from sitl.config import VehicleSpec
from sitl.server import Ports, SitlConfig, SitlServer

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")
GUIDED = {name: number for number, name in mavutil.mode_mapping_acm.items()}["GUIDED"]


@pytest.mark.asyncio
@pytest.mark.timeout(90)
@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed (pip install MAVProxy)")
async def test_mavproxy_guided_arm_throttle_takeoff_5(tmp_path: Path) -> None:
    port = free_port_block(1)
    config = SitlConfig(clock=RealTime(), ports=Ports(remote_base=port, local_base=0, bind_host=LOOPBACK))
    async with SitlServer([VehicleSpec("a", "quad", firmware="ardupilot")], config) as server:
        fw, model = server.vehicles[0].firmware, server.vehicles[0].model
        proc = await asyncio.create_subprocess_exec(
            sys.executable, MAVPROXY, f"--master=udpin:{LOOPBACK}:{port}", f"--state-basedir={tmp_path}",
            "--aircraft=sitl", "--default-modules=mode,arm,cmdlong",
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT,
            cwd=tmp_path,
        )
        console = Console(proc)
        try:
            await console.expect("Detected vehicle 1:1")
            await console.expect("STABILIZE")  # MAVProxy names the boot mode from ArduCopter's table
            await console.type("mode GUIDED")
            await wait_until(lambda: fw.ap_mode == GUIDED, 10.0, "GUIDED by MAVProxy")
            await console.expect("GUIDED")
            await console.type("arm throttle")
            await wait_until(lambda: fw.armed, 10.0, "armed by MAVProxy")
            await console.type("takeoff 5")
            await wait_until(lambda: model.position_ned[2] < -4.8, 20.0, "5 m up after MAVProxy's takeoff 5")
            reached = server.now_s
            await wait_until(lambda: server.now_s > reached + 2.0, 10.0, "2 s more")  # it stays there
            assert model.position_ned[2] == pytest.approx(-5.0, abs=0.3)
            assert fw.ap_mode == GUIDED and fw.armed
        finally:
            await stop(proc)
