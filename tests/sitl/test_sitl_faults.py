"""Robustness and fault injection: garbage on the port, loss, duplication, latency, jitter, reordering."""

from __future__ import annotations

import random
from itertools import pairwise

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import Harness, HarnessFactory

from sitl.faults import Faults, LinkFaults

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def arm_packet(h: Harness) -> bytes:
    packet = mavlink.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(h.client.mav)
    h.client.mav.seq += 1
    return bytes(packet)


async def test_garbage_on_the_port_is_counted_and_dropped(quad: Harness) -> None:
    stats = quad.vehicle.endpoint.stats
    good = arm_packet(quad)
    corrupt = bytearray(arm_packet(quad))
    corrupt[-1] ^= 0xFF  # bad CRC
    unknown = ardupilotmega.MAVLink_ahrs_message(0, 0, 0, 0, 0, 0, 0).pack(ardupilotmega.MAVLink(None, 255, 190))
    noise = random.Random(0).randbytes(300)
    for junk in (noise, b"\xfd\x30\x00", bytes(corrupt), good[:10], bytes(unknown), b"\x00" * 2000):
        quad.client.send_raw(junk)
    quad.client.send_raw(b"hello" + good + b"\xfe\xfe")  # a valid packet between garbage still counts
    await quad.server.step()
    assert stats.rx_datagrams == 7 and stats.rx_messages == 1 and stats.rx_unknown >= 1
    assert stats.rx_bad_packets >= 6 and stats.rx_garbage_bytes >= 2000
    assert [a.result for a in quad.client.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED]
    assert quad.vehicle.firmware.armed and quad.vehicle.firmware.stats.handler_errors == 0
    assert await quad.command(ARM, 0) == mavlink.MAV_RESULT_ACCEPTED  # still serving


async def test_malformed_field_values_do_not_break_the_vehicle(quad: Harness) -> None:
    quad.client.command_long(mavlink.MAV_CMD_DO_SET_MODE, float("nan"), float("inf"), -1e30)
    quad.client.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, *[float("inf")] * 7)
    quad.client.attitude_target((float("inf"), 0, 0, 0), float("nan"))
    quad.client.position_target(0, pos=(float("nan"),) * 3, yaw=float("inf"))
    quad.client.send(mavlink.MAVLink_param_set_message(1, 1, b"SIM_MASS", float("inf"), 9))
    await quad.server.step()
    assert quad.vehicle.firmware.stats.handler_errors == 0
    assert len(quad.client.of_type("COMMAND_ACK")) == 2


async def test_downlink_loss_drops_about_the_configured_fraction(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(downlink=Faults(loss=0.3)), seed=7)
    await h.advance(2.0)
    channel = h.vehicle.endpoint.downlink_stats
    received = len(h.client.datagrams)
    assert received == channel.passed - channel.dropped
    assert channel.dropped / channel.passed == pytest.approx(0.3, abs=0.05)


async def test_uplink_loss_drops_requests_before_the_vehicle_sees_them(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(uplink=Faults(loss=0.5)), seed=3)
    for k in range(300):
        h.client.send(mavlink.MAVLink_ping_message(k, k, 0, 0))
        await h.server.step()
    replies = len(h.client.of_type("PING"))
    channel = h.vehicle.endpoint.uplink_stats
    assert replies == channel.passed - channel.dropped
    assert replies / 300 == pytest.approx(0.5, abs=0.08)


async def test_duplication_delivers_datagrams_twice(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(downlink=Faults(duplicate=1.0)))
    await h.advance(0.2)
    grams = h.client.datagrams
    assert len(grams) % 2 == 0 and grams[0::2] == grams[1::2]
    assert h.vehicle.endpoint.downlink_stats.duplicated == len(grams) // 2


async def test_latency_delays_each_direction_in_simulation_time(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(uplink=Faults(latency_s=0.03), downlink=Faults(latency_s=0.05)))
    fw = h.vehicle.firmware
    h.client.command_long(ARM, 1)
    sent = h.server.now_s
    acted = await h.until(lambda: fw.armed, 1.0, "arming through the uplink latency")
    assert acted == pytest.approx(0.03 + h.server.clock.tick_s, abs=1e-9)  # the datagram is taken in at a tick
    await h.until(lambda: bool(h.client.of_type("COMMAND_ACK")), 1.0, "ACK through the downlink latency")
    assert h.server.now_s - sent == pytest.approx(acted + 0.05 - h.server.clock.tick_s, abs=1e-9)


async def test_jitter_spreads_delays_and_reorders(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(downlink=Faults(latency_s=0.01, jitter_s=0.02)), seed=1)
    lag_ms = []
    for _ in range(300):
        await h.server.step()
        h.pull()
        now_ms = h.server.clock.boot_ms
        lag_ms += [now_ms - m.time_boot_ms for m in h.client.received if m.get_type() == "ATTITUDE"]
        h.client.received.clear()
    assert min(lag_ms) >= 10 and max(lag_ms) <= 30 + 2 and max(lag_ms) - min(lag_ms) >= 14


async def test_reordering_lets_later_datagrams_overtake(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(faults=LinkFaults(downlink=Faults(reorder=0.2)), seed=5)
    await h.advance(1.0)
    seqs = [m.get_seq() for m in h.client.received]
    overtaken = sum(1 for a, b in pairwise(seqs) if (b - a) % 256 > 128)
    channel = h.vehicle.endpoint.downlink_stats
    assert len(seqs) == channel.passed  # all arrive
    assert overtaken == channel.reordered and overtaken / len(seqs) == pytest.approx(0.2 / 1.2, abs=0.05)


async def test_faults_can_be_changed_at_run_time(quad: Harness) -> None:
    quad.server.set_faults(LinkFaults(downlink=Faults(loss=1.0)))
    quad.client.clear()
    await quad.advance(0.5)
    assert quad.client.datagrams == []
    quad.server.set_faults(LinkFaults())
    await quad.advance(0.5)
    assert len(quad.client.datagrams) > 100
