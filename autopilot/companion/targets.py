"""Where the mission's vehicles are: ``--connect NAME=URL[#SYSID]`` and the mission's ``url`` keys.

A URL is a link URL (``udpin://HOST:PORT``, ``udpout://``, ``tcp://``, ``serial:///dev/X:BAUD``),
optionally followed by ``#SYSID`` to pick one autopilot on a connection several vehicles share
(behind mavlink-router); vehicles with the same URL share one connection and one .tlog.
``free_port_block`` finds loopback ports for the bundled SITL (in process or a child process).
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from autopilot.errors import UserError
from autopilot.mission import Mission
from link import COMPANION, Identity, TlogRecorder, open_connection, parse_url
from link.signing import Signing

from .craft import Target

LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class Endpoint:
    url: str
    system_id: int | None = None


def parse_endpoint(text: str, where: str) -> Endpoint:
    """``URL[#SYSID]``; ``UserError`` naming ``where`` for a bad URL or system id."""
    url, _, sysid = text.partition("#")
    try:
        parse_url(url)
    except ValueError as exc:
        raise UserError(f"{where}: {exc}") from None
    if not sysid:
        return Endpoint(url)
    if not sysid.isdigit() or not 1 <= int(sysid) <= 255:
        raise UserError(f"{where}: expected a system id 1..255 after '#', got {sysid!r}")
    return Endpoint(url, int(sysid))


def vehicle_endpoints(mission: Mission, connect: Sequence[str]) -> dict[str, Endpoint]:
    """Every vehicle's endpoint, ``--connect`` over the mission's ``url``; {} when there are none."""
    names = [v.name for v in mission.vehicles]
    endpoints = {v.name: parse_endpoint(v.url, f"{mission.source}: vehicles.{v.name}.url")
                 for v in mission.vehicles if v.url}
    endpoints.update(_connect_endpoints(names, connect))
    missing = [n for n in names if n not in endpoints]
    if endpoints and missing:
        raise UserError(f"--connect: no URL for {', '.join(missing)} (give every vehicle a URL, or none to fly "
                        "the bundled SITL)")
    _check_shared_urls(endpoints)
    return endpoints


def _connect_endpoints(names: Sequence[str], connect: Sequence[str]) -> dict[str, Endpoint]:
    """The endpoints of the ``--connect NAME=URL`` flags (each name a mission vehicle, at most once)."""
    endpoints: dict[str, Endpoint] = {}
    for spec in connect:
        name, sep, text = spec.partition("=")
        if not sep or not name or not text:
            raise UserError(f"--connect: expected NAME=URL, got {spec!r}")
        if name not in names:
            raise UserError(f"--connect: no vehicle named {name!r} in the mission (vehicles: {', '.join(names)})")
        if name in endpoints:
            raise UserError(f"--connect: vehicle {name!r} is given twice")
        endpoints[name] = parse_endpoint(text, f"--connect {name}")
    return endpoints


def _check_shared_urls(endpoints: Mapping[str, Endpoint]) -> None:
    """Vehicles sharing a URL must each name their system id."""
    by_url: dict[str, list[str]] = {}
    for name, endpoint in endpoints.items():
        by_url.setdefault(endpoint.url, []).append(name)
    for url, sharing in by_url.items():
        if len(sharing) > 1 and any(endpoints[n].system_id is None for n in sharing):
            raise UserError(f"--connect: {', '.join(sharing)} share {url}: add #SYSID to each to tell them apart")


@contextlib.asynccontextmanager
async def open_targets(endpoints: Mapping[str, Endpoint], out_dir: Path, unix_time: Callable[[], float],
                       signing_key: bytes | None = None, identity: Identity = COMPANION) -> AsyncIterator[list[Target]]:
    """One connection per distinct URL, each recording ``out_dir/<names>.tlog`` (signed with ``signing_key``)."""
    by_url: dict[str, list[str]] = {}
    for name, endpoint in endpoints.items():
        by_url.setdefault(endpoint.url, []).append(name)
    async with contextlib.AsyncExitStack() as stack:
        targets = []
        for link_id, (url, names) in enumerate(by_url.items()):
            recorder = TlogRecorder(out_dir / f"{'+'.join(names)}.tlog", clock=unix_time)
            signing = None if signing_key is None else Signing(signing_key, link_id=link_id % 256)
            try:
                connection = await open_connection(url, identity=identity, recorder=recorder, signing=signing)
            except (OSError, ImportError) as exc:
                raise UserError(f"--connect: cannot open {url}: {exc}") from None
            stack.push_async_callback(connection.close)
            targets += [Target(name, connection, endpoints[name].system_id) for name in names]
        yield targets


def free_port_block(count: int) -> int:
    """First of ``count`` consecutive UDP ports free on loopback right now."""
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind((LOOPBACK, 0))
            base = probe.getsockname()[1]
        if base + count <= 65535:
            return base
