"""The parameter protocol: list, read, set, PX4's bytewise INT32 encoding, ranges, effects (Lockstep)."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import Harness, HarnessFactory

from sitl.config import DisturbanceConfig
from sitl.parameters import QUAD_PARAMS, ROVER_PARAMS

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def as_wire_int(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def decoded(msg) -> float:
    if msg.param_type == INT32:
        return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    return msg.param_value


async def values(h: Harness) -> dict[str, float]:
    h.client.clear()
    h.client.send(mavlink.MAVLink_param_request_list_message(1, 1))
    await h.server.step()
    return {m.param_id: decoded(m) for m in h.client.of_type("PARAM_VALUE")}


async def set_param(h: Harness, name: str, wire_value: float, wire_type: int) -> float:
    h.client.clear()
    h.client.set_param(name, wire_value, wire_type)
    await h.server.step()
    (reply,) = h.client.of_type("PARAM_VALUE")
    assert reply.param_id == name
    return decoded(reply)


async def test_param_request_list_sends_every_parameter_with_index_count_and_type(quad: Harness) -> None:
    quad.client.send(mavlink.MAVLink_param_request_list_message(1, 1))
    await quad.server.step()
    replies = quad.client.of_type("PARAM_VALUE")
    names = sorted(spec.name for spec in QUAD_PARAMS)
    assert [m.param_id for m in replies] == names
    assert [m.param_index for m in replies] == list(range(len(names)))
    assert {m.param_count for m in replies} == {len(names)}
    types = {m.param_id: m.param_type for m in replies}
    assert types["MAV_SYS_ID"] == INT32 and types["COM_OF_LOSS_T"] == REAL32


async def test_px4_defaults_and_int32_params_are_bytewise(quad: Harness) -> None:
    v = await values(quad)
    assert v["COM_OF_LOSS_T"] == 1.0 and v["COM_OBL_RC_ACT"] == 0 and v["COM_DISARM_LAND"] == 2.0
    assert v["RTL_RETURN_ALT"] == 60.0 and v["MPC_XY_VEL_MAX"] == 5.0 and v["COM_DISARM_PRFLT"] == 10.0
    assert v["MIS_TAKEOFF_ALT"] == 2.5 and v["MAV_SYS_ID"] == 1 and v["NAV_DLL_ACT"] == 0
    assert v["COM_DL_LOSS_T"] == 10 and v["MPC_THR_HOVER"] == 0.5
    assert v["MPC_TILTMAX_AIR"] == pytest.approx(45.0) and v["SIM_MASS"] == pytest.approx(0.65)
    assert v["SIM_UNCERT_ON"] == 0 and v["SIM_DIST_ON"] == 0


async def test_rover_has_the_rover_parameters_and_its_own_system_id(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(["quad:a", "rover:b"])
    h.clients[1].send(mavlink.MAVLink_param_request_list_message(2, 1))
    await h.server.step()
    replies = h.clients[1].of_type("PARAM_VALUE")
    assert sorted(m.param_id for m in replies) == sorted(s.name for s in ROVER_PARAMS)
    assert {m.param_id: decoded(m) for m in replies}["MAV_SYS_ID"] == 2


async def test_param_request_read_by_name_and_by_index(quad: Harness) -> None:
    quad.client.send(mavlink.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1))
    await quad.server.step()
    reply = quad.client.last("PARAM_VALUE")
    assert (reply.param_id, reply.param_value) == ("MIS_TAKEOFF_ALT", 2.5)
    quad.client.send(mavlink.MAVLink_param_request_read_message(1, 1, b"", reply.param_index))
    await quad.server.step()
    assert quad.client.last("PARAM_VALUE").param_id == "MIS_TAKEOFF_ALT"
    quad.client.clear()
    quad.client.send(mavlink.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    quad.client.send(mavlink.MAVLink_param_request_read_message(1, 1, b"", 999))
    await quad.server.step()
    assert quad.client.of_type("PARAM_VALUE") == []


async def test_param_set_in_range_is_applied_and_echoed(quad: Harness) -> None:
    assert await set_param(quad, "MIS_TAKEOFF_ALT", 4.0, REAL32) == 4.0
    assert await set_param(quad, "NAV_DLL_ACT", as_wire_int(3), INT32) == 3
    assert await set_param(quad, "COM_OBL_RC_ACT", 4.0, REAL32) == 4  # C-cast style for an INT32 is accepted
    v = await values(quad)
    assert (v["MIS_TAKEOFF_ALT"], v["NAV_DLL_ACT"], v["COM_OBL_RC_ACT"]) == (4.0, 3, 4)


async def test_param_set_out_of_range_or_mistyped_keeps_the_old_value(quad: Harness) -> None:
    assert await set_param(quad, "MIS_TAKEOFF_ALT", 500.0, REAL32) == 2.5
    assert "value refused" in quad.client.last("STATUSTEXT").text
    assert await set_param(quad, "NAV_DLL_ACT", as_wire_int(9), INT32) == 0
    assert await set_param(quad, "COM_OBL_RC_ACT", 2.5, REAL32) == 0  # not an integer: PX4's default stays
    assert await set_param(quad, "COM_OF_LOSS_T", as_wire_int(3), INT32) == 1.0  # INT32 for a float param
    assert await set_param(quad, "COM_OF_LOSS_T", float("nan"), REAL32) == 1.0
    quad.client.clear()
    quad.client.set_param("NO_SUCH_PARAM", 1.0)
    await quad.server.step()
    assert quad.client.of_type("PARAM_VALUE") == []


async def test_sim_uncertainty_and_mass_params_change_the_plant_only(quad: Harness) -> None:
    model = quad.vehicle.model
    nominal = model.nominal.copy()
    await set_param(quad, "SIM_UNCERT_ON", as_wire_int(1), INT32)
    assert model.plant[2] == pytest.approx(nominal[2] * 2.5) and model.plant[7] == pytest.approx(nominal[7] * 1.75)
    await set_param(quad, "SIM_MASS", 0.8, REAL32)
    assert model.plant[0] == pytest.approx(0.8) and (model.nominal == nominal).all()
    await quad.arm_and_take_off(2.5)
    await quad.advance(3.0)  # the position loop's integrator carries the heavier plant
    assert -model.position_ned[2] == pytest.approx(2.5, abs=0.05)


async def test_sim_dist_on_pushes_a_hovering_vehicle(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(disturbance=DisturbanceConfig(paper=False, onset_s=0.0, ramp_s=0.5, step_mps2=2.0,
                                                            sine_amplitude_mps2=0.0))
    await h.arm_and_take_off(2.5)
    await set_param(h, "SIM_DIST_ON", as_wire_int(1), INT32)
    await h.advance(0.6)
    assert tuple(h.vehicle.model.dist[:2]) == pytest.approx((2.0, 2.0))
    await h.advance(0.4)
    x, y, _ = h.vehicle.model.position_ned
    assert x > 0.02 and y > 0.02  # pushed north-east before the integrators catch up
    await set_param(h, "SIM_DIST_ON", as_wire_int(0), INT32)
    assert tuple(h.vehicle.model.dist) == (0.0, 0.0, 0.0)


async def test_mpc_thr_hover_scales_the_position_loop_thrust(quad: Harness) -> None:
    await quad.arm_and_take_off(2.5)
    before = -quad.vehicle.model.position_ned[2]
    await set_param(quad, "MPC_THR_HOVER", 0.6, REAL32)
    await quad.advance(1.0)  # believes it needs more thrust: climbs until the integrator catches up
    assert -quad.vehicle.model.position_ned[2] - before > 0.05
