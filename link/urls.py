"""Parsing of MAVSDK-style connection URLs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["DEFAULT_BAUDRATE", "Endpoint", "NetworkEndpoint", "SerialEndpoint", "parse_url"]

DEFAULT_BAUDRATE = 57600

NetworkScheme = Literal["udpin", "udpout", "tcp"]

_EXPECTED = (
    "expected udpin://HOST:PORT, udp://HOST:PORT (alias of udpin), udpout://HOST:PORT, "
    "tcp://HOST:PORT or serial:///dev/DEVICE[:BAUD]"
)


@dataclass(frozen=True, slots=True)
class NetworkEndpoint:
    """A UDP or TCP endpoint.

    ``udpin`` listens on ``host:port`` (empty host means all interfaces, port 0
    an ephemeral port); ``udpout`` and ``tcp`` talk to ``host:port``.
    """

    scheme: NetworkScheme
    host: str
    port: int


@dataclass(frozen=True, slots=True)
class SerialEndpoint:
    """A serial device with its baud rate."""

    device: str
    baudrate: int


Endpoint = NetworkEndpoint | SerialEndpoint


def parse_url(url: str) -> Endpoint:
    """Parse ``url`` into an endpoint; raise ``ValueError`` naming the URL and the expected forms."""
    scheme, separator, rest = url.partition("://")
    if not separator:
        raise _invalid(url, "missing '://'")
    scheme = scheme.lower()
    if scheme == "serial":
        return _parse_serial(url, rest)
    if scheme == "udp":
        scheme = "udpin"
    if scheme not in ("udpin", "udpout", "tcp"):
        raise _invalid(url, f"unknown scheme {scheme!r}")
    host, port = _split_host_port(url, rest)
    if scheme == "udpin":
        return NetworkEndpoint("udpin", host or "0.0.0.0", port)
    if not host:
        raise _invalid(url, f"{scheme} needs a host to connect to")
    if port == 0:
        raise _invalid(url, f"{scheme} needs a non-zero port to connect to")
    return NetworkEndpoint(scheme, host, port)  # type: ignore[arg-type]  # narrowed by the check above


def _split_host_port(url: str, rest: str) -> tuple[str, int]:
    host, colon, port_text = rest.rpartition(":")
    if not colon:
        raise _invalid(url, "missing ':PORT'")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise _invalid(url, "IPv6 hosts must be written in brackets, e.g. [::1]")
    if "/" in host or "/" in port_text:
        raise _invalid(url, "unexpected '/' in HOST:PORT")
    if not port_text.isdigit():
        raise _invalid(url, f"port {port_text!r} is not a number")
    port = int(port_text)
    if port > 65535:
        raise _invalid(url, f"port {port} is out of range 0-65535")
    return host, port


def _parse_serial(url: str, rest: str) -> SerialEndpoint:
    device, colon, baud_text = rest.rpartition(":")
    if not colon or not baud_text.isdigit():
        device, baud_text = rest, str(DEFAULT_BAUDRATE)
    if not device:
        raise _invalid(url, "missing serial device")
    baudrate = int(baud_text)
    if baudrate <= 0:
        raise _invalid(url, "baud rate must be positive")
    return SerialEndpoint(device, baudrate)


def _invalid(url: str, reason: str) -> ValueError:
    return ValueError(f"invalid MAVLink URL {url!r}: {reason}; {_EXPECTED}")
