"""Connection URL parsing."""

from __future__ import annotations

import pytest

from link.urls import NetworkEndpoint, SerialEndpoint, parse_url


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin://0.0.0.0:14550", NetworkEndpoint("udpin", "0.0.0.0", 14550)),
        ("udp://:14540", NetworkEndpoint("udpin", "0.0.0.0", 14540)),
        ("UDP://127.0.0.1:0", NetworkEndpoint("udpin", "127.0.0.1", 0)),
        ("udpout://192.168.1.10:14555", NetworkEndpoint("udpout", "192.168.1.10", 14555)),
        ("tcp://localhost:5760", NetworkEndpoint("tcp", "localhost", 5760)),
        ("udpin://[::1]:14550", NetworkEndpoint("udpin", "::1", 14550)),
        ("serial:///dev/ttyUSB0:57600", SerialEndpoint("/dev/ttyUSB0", 57600)),
        ("serial:///dev/ttyACM0:921600", SerialEndpoint("/dev/ttyACM0", 921600)),
        ("serial:///dev/ttyUSB0", SerialEndpoint("/dev/ttyUSB0", 57600)),
        ("serial://COM3:115200", SerialEndpoint("COM3", 115200)),
    ],
)
def test_valid_urls(url: str, expected: object) -> None:
    assert parse_url(url) == expected


@pytest.mark.parametrize(
    ("url", "reason"),
    [
        ("127.0.0.1:14550", "missing '://'"),
        ("http://127.0.0.1:80", "unknown scheme 'http'"),
        ("udpin://127.0.0.1", "missing ':PORT'"),
        ("udpin://127.0.0.1:abc", "is not a number"),
        ("udpin://127.0.0.1:70000", "out of range"),
        ("udpout://:14550", "needs a host"),
        ("tcp://127.0.0.1:0", "non-zero port"),
        ("udpin://::1:14550", "brackets"),
        ("udpin://host/path:1", "unexpected '/'"),
        ("serial://", "missing serial device"),
        ("serial:///dev/ttyUSB0:0", "baud rate must be positive"),
    ],
)
def test_bad_urls_name_the_url_and_the_expected_forms(url: str, reason: str) -> None:
    with pytest.raises(ValueError) as raised:
        parse_url(url)
    message = str(raised.value)
    assert repr(url) in message
    assert reason in message
    assert "udpin://HOST:PORT" in message and "serial:///dev/DEVICE[:BAUD]" in message
