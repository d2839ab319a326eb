"""``formation sitl --signing-key / --allow``: key files (hex, passphrase, bad), the start-up warning, a signed run."""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import signal
import socket
import sys

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import LOOPBACK, free_port_block

from autopilot import sitl_cli as cli
from link import signing as link_signing
from sitl import signing as sitl_signing

MAIN = "import argparse, sys; from sitl import cli; p = argparse.ArgumentParser(); cli.add_arguments(p); " \
       "sys.exit(cli.run(p.parse_args(sys.argv[1:])))"
HEX = "00112233445566778899aabbccddeeff" * 2


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return parser.parse_args(argv)


@pytest.mark.parametrize("module", [link_signing, sitl_signing])
@pytest.mark.parametrize(("text", "key"), [
    (HEX, bytes.fromhex(HEX)),
    (HEX.upper() + "\n", bytes.fromhex(HEX)),
    ("correct horse battery staple\n", hashlib.sha256(b"correct horse battery staple").digest()),  # MAVProxy's rule
    (HEX[:-1], hashlib.sha256(HEX[:-1].encode()).digest()),  # 63 hex digits: a passphrase
])
def test_key_files_hold_hex_or_a_passphrase(tmp_path, module, text, key) -> None:
    path = tmp_path / "key"
    path.write_text(text)
    assert module.read_key_file(path) == key


@pytest.mark.parametrize("module", [link_signing, sitl_signing])
def test_unreadable_and_empty_key_files_are_one_line_errors(tmp_path, module) -> None:
    with pytest.raises(module.SigningKeyError, match=r"cannot read signing key file .*missing") as missing:
        module.read_key_file(tmp_path / "missing")
    (tmp_path / "empty").write_text(" \n\n")
    with pytest.raises(module.SigningKeyError, match="is empty") as empty:
        module.read_key_file(tmp_path / "empty")
    assert "\n" not in str(missing.value) + str(empty.value)


@pytest.mark.parametrize(("argv", "named"), [
    (("--signing-key", "/nonexistent/key"), "--signing-key: cannot read signing key file /nonexistent/key"),
    (("--allow", "0"), "--allow"),
    (("--allow", "1:300"), "--allow"),
    (("--allow", "one"), "--allow"),
])
def test_bad_signing_arguments_exit_2_with_one_line(argv, named, capsys) -> None:
    assert cli.run(parse("--vehicle", "quad:a", *argv)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"formation sitl: {named}")


def test_key_file_from_the_environment(tmp_path, monkeypatch) -> None:
    path = tmp_path / "key"
    path.write_text(HEX)
    monkeypatch.setenv("MAVFORMATION_SIGNING_KEY_FILE", str(path))
    server = cli.build_server(parse("--vehicle", "quad:a", "--allow", "255:190", "--allow", "7"))
    assert server.config.signing_key == bytes.fromhex(HEX) and server.signing
    assert server.config.allow == ((255, 190), (7, None))
    assert cli.sitl_cli.startup_warning(server) is None


def test_without_signing_or_allow_list_a_warning(monkeypatch) -> None:
    monkeypatch.delenv("MAVFORMATION_SIGNING_KEY_FILE", raising=False)
    server = cli.build_server(parse("--vehicle", "quad:a"))
    assert not server.signing and "any peer" in cli.sitl_cli.startup_warning(server)
    assert cli.sitl_cli.startup_warning(cli.build_server(parse("--vehicle", "quad:a", "--allow", "9"))) is None


@pytest.mark.asyncio
@pytest.mark.timeout(60)
async def test_a_signing_sitl_sends_signed_heartbeats_and_does_not_warn(tmp_path) -> None:
    key_file = tmp_path / "key"
    key_file.write_text("passphrase")
    key = hashlib.sha256(b"passphrase").digest()
    base = free_port_block(2)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind((LOOPBACK, base))
    listener.setblocking(False)
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-c", MAIN, "--vehicle", "quad:alpha", "--base-port", str(base), "--local-base-port",
        str(base + 1), "--bind", LOOPBACK, "--signing-key", str(key_file),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    try:
        decoder = mavlink.MAVLink(None)
        decoder.signing.secret_key = key  # pymavlink refuses anything not signed with it
        loop = asyncio.get_running_loop()
        async with asyncio.timeout(30):
            while True:
                msgs = decoder.parse_buffer(await loop.sock_recv(listener, 65535)) or []
                if any(m.get_type() == "HEARTBEAT" and m.get_signed() for m in msgs):
                    break
        proc.send_signal(signal.SIGINT)
        out, err = await asyncio.wait_for(proc.communicate(), 20)
    finally:
        listener.close()
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, err.decode()
    assert "signing: required" in out.decode() and "warning" not in err.decode()
