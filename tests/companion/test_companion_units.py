"""Companion pieces without MAVLink: measured state, paths, clock offset, flight modes, URLs, CLI errors."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from companion_helpers import PAPER, hover_mission
from pymavlink.dialects.v20 import common as mavlink

from autopilot.cli import main
from autopilot.companion.clock_sync import ClockOffset
from autopilot.companion.control_tick import ControlTick
from autopilot.companion.flight_modes import flight_modes
from autopilot.companion.measurement import MeasuredState
from autopilot.companion.paths import (
    PathError,
    Quintic,
    approach_plan,
    check_separation,
    path_tables,
    raise_references,
    rest_state,
    start_slots,
    stop_paths,
)
from autopilot.companion.setpoint_paths import setpoint_path
from autopilot.companion.targets import vehicle_endpoints
from autopilot.control.formation import REF_ACC, REF_N, REF_POS, REF_VEL, REF_YAW, REF_YAW_RATE
from autopilot.control.loop import M_N, M_POS, M_RATE, M_SPEED, M_VEL
from autopilot.control.rotation import body_rates, euler_rates
from autopilot.errors import UserError
from autopilot.formation_loop import FormationLoop
from autopilot.mission import load_mission, parse_mission
from link import Attitude, Heartbeat, LandedState, PositionNed, UnsupportedVehicle, do_set_mode_params


@pytest.mark.parametrize("euler", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (-0.6, 0.5, -2.5)])
def test_euler_rates_invert_the_body_rates(euler) -> None:
    rates = (0.4, -0.7, 1.1)
    assert euler_rates(euler[0], euler[1], body_rates(euler, rates)) == pytest.approx(rates, abs=1e-12)


def _samples(position=(1.0, 2.0, -3.0), velocity=(0.5, 0.0, 0.0), yaw=math.pi / 2, yaw_rate=0.2):
    return (PositionNed(received_at=0.0, time_boot_ms=10, position=position, velocity=velocity,
                        source="LOCAL_POSITION_NED"),
            Attitude(received_at=0.0, time_boot_ms=10, quaternion=(1.0, 0.0, 0.0, 0.0), roll=0.0, pitch=0.0, yaw=yaw,
                     body_rates=(0.0, 0.0, yaw_rate)))


def test_measured_state_in_the_mission_frame_and_a_rovers_controlled_point() -> None:
    row = np.zeros(M_N)
    MeasuredState(False, origin=(10.0, 0.0, 0.0)).fill(*_samples(), row)
    assert row[M_POS:M_POS + 3] == pytest.approx((11.0, 2.0, -3.0)) and row[M_SPEED] == 0.0
    assert row[M_RATE + 2] == pytest.approx(0.2)
    MeasuredState(True, point_offset_m=0.5).fill(*_samples(velocity=(0.0, 1.0, 0.0)), row)  # facing east at 1 m/s
    assert row[M_POS:M_POS + 2] == pytest.approx((1.0, 2.5))  # the point 0.5 m ahead of the axle
    assert row[M_VEL:M_VEL + 2] == pytest.approx((-0.1, 1.0))  # plus the turn: omega x a
    assert row[M_SPEED] == pytest.approx(1.0)


@pytest.mark.parametrize("yaw", [0.0, 0.6, 2.5, -2.0])
def test_a_rovers_controlled_point_is_ahead_along_its_heading_at_any_heading(yaw) -> None:
    """The point P = axle + a (cos yaw, sin yaw) of a rigid body turning at r moves at v_axle + r a (-sin, cos)."""
    a, yaw_rate, axle, axle_vel = 0.5, 0.7, (1.0, 2.0, -3.0), (0.4, -0.3, 0.0)
    row = np.zeros(M_N)
    samples = _samples(position=axle, velocity=axle_vel, yaw=yaw, yaw_rate=yaw_rate)
    MeasuredState(True, point_offset_m=a).fill(*samples, row)
    ahead = np.array([math.cos(yaw), math.sin(yaw)])
    offset = row[M_POS:M_POS + 2] - np.array(axle[:2])
    assert np.linalg.norm(offset) == pytest.approx(a, abs=1e-12)
    assert offset @ ahead == pytest.approx(a, abs=1e-12)  # ahead, not behind or beside
    turn = np.array([-math.sin(yaw), math.cos(yaw)])  # omega x (a ahead) / (r a)
    assert row[M_VEL:M_VEL + 2] == pytest.approx(np.array(axle_vel[:2]) + yaw_rate * a * turn, abs=1e-12)
    assert row[M_SPEED] == pytest.approx(np.array(axle_vel[:2]) @ ahead, abs=1e-12)  # forward speed: no turn share


def test_a_stop_path_only_slows_down_and_comes_to_rest() -> None:
    """From a moving reference the stop path decelerates monotonically: it never speeds up or turns back."""
    mission = load_mission(PAPER)
    loop = FormationLoop.from_mission(mission, rate_hz=100.0)
    states = np.zeros((2, REF_N))
    states[0, REF_POS:REF_POS + 3], states[0, REF_VEL:REF_VEL + 3] = (5.0, -1.0, -4.0), (1.5, 2.0, -0.5)
    states[1, REF_POS:REF_POS + 3], states[1, REF_VEL:REF_VEL + 3] = (0.0, 3.0, 0.0), (-0.8, 0.0, 0.0)
    ends, duration = stop_paths(states)
    tables = path_tables(states, ends, duration, loop.dt)
    for i in range(2):
        v0 = states[i, REF_VEL:REF_VEL + 3]
        vel = tables[i, :, REF_VEL:REF_VEL + 3]
        speed = np.linalg.norm(vel, axis=1)
        assert np.all(np.diff(speed) <= 1e-9)  # never faster than a tick before
        assert np.all(vel @ v0 >= -1e-9)  # never backwards
        assert speed[-1] == pytest.approx(0.0, abs=1e-9)
        travelled = tables[i, -1, REF_POS:REF_POS + 3] - states[i, REF_POS:REF_POS + 3]
        assert np.linalg.norm(travelled) <= np.linalg.norm(v0) * duration  # less than at constant speed


def test_quintic_meets_both_reference_states() -> None:
    start, end = np.zeros(REF_N), np.zeros(REF_N)
    start[REF_POS:REF_POS + 3] = (0.0, 0.0, 0.0)
    end[REF_POS:REF_POS + 3] = (1.0, 2.0, -5.0)
    end[REF_VEL:REF_VEL + 3] = (0.0, 0.1, -1.0)
    end[REF_ACC:REF_ACC + 3] = (0.2, 0.0, 0.0)
    start[REF_YAW], end[REF_YAW], end[REF_YAW_RATE] = 3.0, -3.0, 0.3  # the short way round, through pi
    samples = Quintic(start, end, 6.0).evaluate(np.array([0.0, 6.0, 9.0])).table()
    assert samples[0] == pytest.approx(start)
    expected = end.copy()
    expected[REF_YAW] = 3.0 + math.remainder(-6.0, 2 * math.pi)
    assert samples[1] == pytest.approx(expected) and samples[2] == pytest.approx(samples[1])
    assert abs(samples[1, REF_YAW] - 3.0) < math.pi


def test_the_approach_ends_with_the_missions_initial_velocity_and_acceleration() -> None:
    mission = load_mission(PAPER)
    loop = FormationLoop.from_mission(mission, rate_hz=100.0)
    assert raise_references(loop, mission) == pytest.approx(5.0)  # the spiral starts at down = 0
    starts = np.stack([rest_state(np.r_[p, np.zeros(M_N - 3)])
                       for p in ((0, 0, 0), (-2, -2, 0), (-2, 2, 0), (-3, 0, 0))])
    tables, duration = approach_plan(loop, starts, mission.fly.approach_speed_mps)
    slots = start_slots(loop)
    assert tables.shape[1] == round(duration / loop.dt) + 1 and duration == pytest.approx(1.875 * 5.0 / 1.5, abs=0.01)
    for i in range(3):  # quads: slot position, velocity and acceleration of the climbing spiral at t = 0
        assert tables[i, -1, :REF_YAW] == pytest.approx(slots[i, :REF_YAW], abs=1e-9)
    assert slots[0, REF_VEL:REF_VEL + 3] == pytest.approx((0.0, 0.1, -1.0))
    assert slots[0, REF_ACC:REF_ACC + 3] == pytest.approx((0.2, 0.0, 0.0))
    assert tables[3, -1, REF_POS + 2] == 0.0 and tables[3, -1, REF_VEL + 2] == 0.0  # the rover stays on the ground
    check_separation(tables, ["leader", "f1", "f2", "ugv"], loop.dt)


def test_a_mission_high_enough_is_not_raised() -> None:
    text = PAPER.read_text().replace("start_ned_m = [0.0, 0.0, 0.0]", "start_ned_m = [0.0, 0.0, -8.0]")
    mission = parse_mission(text, "<high>")
    loop = FormationLoop.from_mission(mission, rate_hz=100.0)
    assert raise_references(loop, mission) == 0.0


def test_slots_of_a_turning_leader_move_with_it() -> None:
    text = PAPER.read_text().replace("climb_rate_mps = 1.0",
                                     "climb_rate_mps = 1.0\nyaw_rate_radps = 0.4\nyaw_rad = 0.3")
    loop = FormationLoop.from_mission(parse_mission(text, "<turning>"), rate_hz=100.0)
    h = 1e-4
    slots = start_slots(loop)
    shifted = loop.traj_tables.copy()
    loop.traj_tables[:, 0] = _advance(loop.traj_tables[:, 0], h)
    ahead = start_slots(loop)
    loop.traj_tables[:] = shifted
    for i in (1, 2, 3):  # the slot velocity is the derivative of the slot position
        velocity = (ahead[i, REF_POS:REF_POS + 2] - slots[i, REF_POS:REF_POS + 2]) / h
        assert slots[i, REF_VEL:REF_VEL + 2] == pytest.approx(velocity, abs=1e-3)


def _advance(rows: np.ndarray, h: float) -> np.ndarray:
    out = rows.copy()
    out[:, REF_POS:REF_POS + 3] += h * rows[:, REF_VEL:REF_VEL + 3] + 0.5 * h * h * rows[:, REF_ACC:REF_ACC + 3]
    out[:, REF_VEL:REF_VEL + 3] += h * rows[:, REF_ACC:REF_ACC + 3]
    out[:, REF_YAW] += h * rows[:, REF_YAW_RATE]
    return out


def test_crossing_approach_paths_are_refused() -> None:
    loop = FormationLoop.from_mission(hover_mission(), rate_hz=50.0)
    raise_references(loop, hover_mission())
    swapped = np.stack([rest_state(np.r_[p, np.zeros(M_N - 3)]) for p in ((0, 0, 0), (-2, 2, 0), (-2, -2, 0))])
    tables, _ = approach_plan(loop, swapped, 1.5)  # f1 and f2 start on each other's side
    with pytest.raises(PathError, match="f1 and f2"):
        check_separation(tables, ["leader", "f1", "f2"], loop.dt)


class _FakeVehicle:
    """What ClockOffset uses of a vehicle: ``listen`` (the messages the handle accepted)."""

    def __init__(self) -> None:
        self.handler = None

    def listen(self, handler):
        self.handler = handler
        return lambda: None


def test_clock_offset_is_bounded_by_telemetry_and_timesync() -> None:
    now = [100.0]
    vehicle = _FakeVehicle()
    offset = ClockOffset(vehicle, lambda: now[0])  # type: ignore[arg-type]
    deliver = vehicle.handler
    true_offset, latency = 5.0, 0.02  # vehicle clock = ours + 5 s; 20 ms each way
    deliver(mavlink.MAVLink_attitude_message(round((now[0] - latency + true_offset) * 1e3), 0, 0, 0, 0, 0, 0))
    assert offset.offset_s is None  # one bound only
    request = now[0] - 2 * latency
    deliver(mavlink.MAVLink_timesync_message(round((request + latency + true_offset) * 1e9), round(request * 1e9)))
    assert offset.offset_s == pytest.approx(true_offset, abs=1e-3)
    position = mavlink.MAVLink_local_position_ned_message(round((now[0] - latency + true_offset) * 1e3),
                                                          0, 0, 0, 0, 0, 0)
    deliver(position)
    assert offset.delay_s == pytest.approx(latency, abs=1e-3)
    early = mavlink.MAVLink_timesync_message(round((request + true_offset - 0.1) * 1e9), round(request * 1e9))
    deliver(early)  # stamped before our request could arrive: the telemetry bound wins
    assert offset.offset_s == pytest.approx(true_offset - latency, abs=1e-3)


def _heartbeat(autopilot: int, vehicle_type: int) -> Heartbeat:
    return Heartbeat(received_at=0.0, autopilot=autopilot, vehicle_type=vehicle_type, base_mode=0, custom_mode=0,
                     system_status=0, mode="UNKNOWN")


@pytest.mark.parametrize(("autopilot", "vehicle_type", "is_quad", "offboard", "hold", "land", "offboard_param2"), [
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR, True, "OFFBOARD", "AUTO.LOITER", "AUTO.LAND", 6),
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_GROUND_ROVER, False, "OFFBOARD", "AUTO.LOITER", "AUTO.LOITER", 6),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR, True, "GUIDED_NOGPS", "BRAKE", "LAND", 20),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_GROUND_ROVER, False, "GUIDED", "HOLD", "HOLD", 15),
])
def test_flight_modes_of_px4_and_ardupilot(autopilot, vehicle_type, is_quad, offboard, hold, land,
                                           offboard_param2) -> None:
    modes = flight_modes(_heartbeat(autopilot, vehicle_type), is_quad)
    assert (modes.offboard, modes.hold, modes.land) == (offboard, hold, land)
    assert do_set_mode_params(autopilot, vehicle_type, modes.offboard)[1] == offboard_param2


def test_vehicle_endpoints_from_the_command_line_and_the_mission() -> None:
    mission = hover_mission()
    assert vehicle_endpoints(mission, []) == {}
    endpoints = vehicle_endpoints(mission, ["leader=udpin://0.0.0.0:14540", "f1=udp://:14541",
                                            "f2=tcp://10.0.0.2:5760#3"])
    assert endpoints["f2"].url == "tcp://10.0.0.2:5760" and endpoints["f2"].system_id == 3
    shared = ["leader=udpin://0.0.0.0:14550#1", "f1=udpin://0.0.0.0:14550#2", "f2=udpin://0.0.0.0:14550#3"]
    assert {e.system_id for e in vehicle_endpoints(mission, shared).values()} == {1, 2, 3}


@pytest.mark.parametrize(("connect", "message"), [
    (["leader=udpin://0.0.0.0:14540"], "no URL for f1, f2"),
    (["ghost=udpin://0.0.0.0:14540"], "no vehicle named 'ghost'"),
    (["leader"], "expected NAME=URL"),
    (["leader=http://x:1", "f1=udp://:2", "f2=udp://:3"], "unknown scheme 'http'"),
    (["leader=udp://:1#0", "f1=udp://:2", "f2=udp://:3"], "system id 1..255"),
    (["leader=udp://:1", "leader=udp://:2"], "given twice"),
    (["leader=udp://:1", "f1=udp://:1", "f2=udp://:3"], "add #SYSID"),
])
def test_bad_connect_specs_are_user_errors(connect, message) -> None:
    with pytest.raises(UserError, match=message):
        vehicle_endpoints(hover_mission(), connect)


@pytest.mark.parametrize(("args", "message"), [
    (["--rate", "300"], "--rate: expected a rate in 20..250 Hz, got 300"),
    (["--rate", "10"], "--rate: expected a rate in 20..250 Hz"),
    (["--connect", "nobody=udp://:14540"], "--connect: no vehicle named 'nobody'"),
    (["--connect", "leader=bogus"], "invalid MAVLink URL 'bogus'"),
    (["--link-loss", "1.5"], "--link-loss: expected a probability"),
    (["--lockstep", "--speedup", "3"], "--speedup: not with --lockstep"),
])
def test_fly_user_errors_print_one_line_and_exit_2(args, message, tmp_path, capsys) -> None:
    assert main(["fly", str(PAPER), "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.startswith("formation fly: error:") and "\n" not in err


def test_bundled_only_options_are_refused_with_urls(tmp_path, capsys) -> None:
    urls = [f"--connect={n}=udpin://127.0.0.1:{14540 + i}" for i, n in enumerate(("leader", "f1", "f2", "ugv"))]
    assert main(["fly", str(PAPER), "--out", str(tmp_path), "--link-latency-ms", "20", *urls]) == 2
    assert "--link-latency-ms: only for the bundled SITL" in capsys.readouterr().err


@pytest.mark.parametrize(("autopilot", "vehicle_type", "is_quad", "path"), [
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_QUADROTOR, True, "Px4QuadAttitude"),
    (mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_TYPE_GROUND_ROVER, False, "Px4RoverVelocity"),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR, True, "ArduCopterGuidedNoGpsAttitude"),
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_GROUND_ROVER, False, "ArduRoverVelocity"),
])
def test_each_autopilot_and_vehicle_kind_has_its_setpoint_path(autopilot, vehicle_type, is_quad, path) -> None:
    class Connected:
        heartbeat = _heartbeat(autopilot, vehicle_type)

    chosen = setpoint_path("v1", Connected(), is_quad)  # type: ignore[arg-type]  # only the HEARTBEAT is read
    assert type(chosen).__name__ == path and chosen.modes == flight_modes(Connected.heartbeat, is_quad)
    assert not chosen.is_open


def test_other_autopilots_have_no_setpoint_path() -> None:
    class Connected:
        heartbeat = _heartbeat(mavlink.MAV_AUTOPILOT_GENERIC, mavlink.MAV_TYPE_QUADROTOR)

    with pytest.raises(UnsupportedVehicle):
        setpoint_path("v1", Connected(), True)  # type: ignore[arg-type]


@pytest.mark.parametrize(("armed", "landed_state", "disarmed"), [
    (False, LandedState.ON_GROUND, True),
    (False, None, True),  # a vehicle without EXTENDED_SYS_STATE: the HEARTBEATs alone
    (False, LandedState.IN_AIR, False),  # HEARTBEAT and landed state disagree: not acted on
    (True, LandedState.ON_GROUND, False),
    (None, LandedState.ON_GROUND, False),
])
def test_a_disarm_is_acted_on_only_when_the_landed_state_agrees(armed, landed_state, disarmed) -> None:
    craft = SimpleNamespace(link=SimpleNamespace(armed=armed, landed_state=landed_state))
    assert ControlTick._disarmed(craft) is disarmed  # type: ignore[arg-type]
