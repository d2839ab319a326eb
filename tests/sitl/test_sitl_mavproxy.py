"""MAVProxy from PyPI, headless (``--daemon``), connects and fetches the parameter list (smoke test)."""

from __future__ import annotations

import asyncio
import shutil
import sys
from pathlib import Path

import pytest
from sitl_harness import LOOPBACK, free_port_block

from sitl.clock import RealTime
from sitl.parameters import QUAD_PARAMS
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent)) or shutil.which("mavproxy.py")


def _saved_parameters(state_dir: Path) -> dict[str, str]:
    """The one ``mav.parm`` MAVProxy saved under ``state_dir``, as name -> value text."""
    (parm,) = state_dir.glob("sitl/logs/*/*/mav.parm")
    return dict(line.split() for line in parm.read_text().splitlines() if line.strip())


@pytest.mark.asyncio
@pytest.mark.timeout(60)
@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed (pip install MAVProxy)")
async def test_mavproxy_connects_and_fetches_the_parameters(tmp_path: Path) -> None:
    port = free_port_block(1)
    config = SitlConfig(clock=RealTime(), ports=Ports(remote_base=port, local_base=0, bind_host=LOOPBACK))
    async with SitlServer([parse_vehicle_spec("quad:a")], config):
        proc = await asyncio.create_subprocess_exec(
            sys.executable, MAVPROXY, f"--master=udpin:{LOOPBACK}:{port}", "--daemon", f"--state-basedir={tmp_path}",
            "--aircraft=sitl", "--default-modules=param", "--cmd=param fetch",
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.STDOUT, cwd=tmp_path)
        output = []
        try:
            async with asyncio.timeout(40):
                while True:
                    line = (await proc.stdout.readline()).decode()
                    assert line, "MAVProxy exited:\n" + "".join(output)
                    output.append(line)
                    if "Received" in line and "parameters" in line:
                        break
        finally:
            proc.terminate()
            await proc.wait()
    text = "".join(output)
    assert "Detected vehicle 1:1" in text and f"Received {len(QUAD_PARAMS)} parameters" in text
    saved = await asyncio.to_thread(_saved_parameters, tmp_path)
    assert float(saved["MIS_TAKEOFF_ALT"]) == 2.5
    assert saved["MAV_SYS_ID"] == "1" and saved["COM_DL_LOSS_T"] == "10"  # INT32 decoded bytewise, as PX4's
