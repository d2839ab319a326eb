"""``formation sitl``: argument errors (exit 2, one line), a real run until SIGINT, benchmark arguments."""

from __future__ import annotations

import argparse
import asyncio
import signal
import socket
import sys

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import LOOPBACK, free_port_block

from autopilot import sitl_cli as cli
from sitl import bench
from sitl import cli as sitl_only_cli

MAIN = "import argparse, sys; from sitl import cli; p = argparse.ArgumentParser(); cli.add_arguments(p); " \
       "sys.exit(cli.run(p.parse_args(sys.argv[1:])))"


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize(("argv", "named"), [
    ((), "mission"),
    (("--vehicle", "plane:x"), "--vehicle"),
    (("--vehicle", "quad:a", "--vehicle", "quad:a"), "--vehicle"),
    (("missions/paper-spiral.toml", "--vehicle", "quad:a"), "--vehicle"),
    (("missions/no-such.toml",), "missions/no-such.toml"),
    (("--vehicle", "quad:a", "--loss", "1.5"), "--loss"),
    (("--vehicle", "quad:a", "--latency-ms", "-1"), "--latency-ms"),
    (("--vehicle", "quad:a", "--speedup", "0"), "--speedup"),
    (("--vehicle", "quad:a", "--base-port", "70000"), "--base-port"),
    (("--vehicle", "quad:a", "--lockstep", "--speedup", "2"), "--speedup"),
])
def test_user_errors_exit_2_with_one_line_naming_the_argument(argv, named, capsys) -> None:
    assert cli.run(parse(*argv)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("formation sitl: ") and named in err


def test_the_sitl_alone_does_not_read_missions(capsys) -> None:
    parser = argparse.ArgumentParser()
    sitl_only_cli.add_arguments(parser)
    assert sitl_only_cli.run(parser.parse_args(["missions/paper-spiral.toml"])) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("formation sitl: mission: ")


def test_bad_mission_file_is_a_user_error(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration_s = 1.0\n')
    assert cli.run(parse(str(bad))) == 2
    assert str(bad) in capsys.readouterr().err


def test_arguments_build_the_described_server() -> None:
    server = cli.build_server(parse("missions/paper-spiral.toml", "--lockstep", "--frame-ms", "4", "--loss", "0.1",
                                    "--latency-ms", "20", "--seed", "9", "--base-port", "20000"))
    assert server.config.clock.frame_s == pytest.approx(0.004) and server.config.seed == 9
    assert server.config.faults.uplink.loss == 0.1 and server.config.faults.downlink.latency_s == pytest.approx(0.02)
    assert [v.remote[1] for v in server.vehicles] == [20000, 20001, 20002, 20003]


@pytest.mark.asyncio
@pytest.mark.timeout(60)
async def test_run_serves_until_sigint_and_exits_0() -> None:
    base = free_port_block(4)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind((LOOPBACK, base))
    listener.setblocking(False)
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-c", MAIN, "--vehicle", "quad:alpha", "--vehicle", "rover:beta", "--base-port", str(base),
        "--local-base-port", str(base + 2), "--bind", LOOPBACK, "--speedup", "2",
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    try:
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(30):  # the first HEARTBEAT of vehicle 1 arrives on BASE_PORT
            while True:
                msgs = mavlink.MAVLink(None).parse_buffer(await loop.sock_recv(listener, 65535)) or []
                if any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in msgs):
                    break
        proc.send_signal(signal.SIGINT)
        out, err = await asyncio.wait_for(proc.communicate(), 20)
    finally:
        listener.close()
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, err.decode()
    text = out.decode()
    for expected in ("alpha", "beta", "rover", f"{base + 3}", f"{LOOPBACK}:{base}", f"udpin://0.0.0.0:{base + 1}"):
        assert expected in text


def test_port_in_use_exits_1(capsys) -> None:
    base = free_port_block(2)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind((LOOPBACK, base))
    try:
        args = parse("--vehicle", "quad:a", "--local-base-port", str(base), "--base-port", str(base + 1), "--bind",
                     LOOPBACK)
        assert cli.run(args) == 1
    finally:
        blocker.close()
    assert "cannot open the vehicle ports" in capsys.readouterr().err


def test_bench_arguments() -> None:
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--seconds", "1", "--max-speedup", "4"])
    assert args.seconds == 1.0 and args.max_speedup == 4.0
