"""ArduPilot specifics the phases rely on, against a fake ArduPilot copter (a link connection on loopback)."""

from __future__ import annotations

from collections.abc import AsyncIterator

import numpy as np
import pytest
import pytest_asyncio
from pymavlink.dialects.v20 import common as mavlink

from autopilot.companion.errors import FlightError
from autopilot.companion.flight_modes import check_thrust_semantics, flight_modes
from autopilot.companion.setpoint_paths import ArduCopterGuidedNoGpsAttitude, setpoint_path
from autopilot.companion.vehicle_params import read_param
from autopilot.control.loop import SP_N
from link import Connection, Identity, Vehicle, do_set_mode_params, open_connection, wait_vehicle

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(30)]


class FakeArduCopter:
    """Answers HEARTBEATs and PARAM_REQUEST_READ (one parameter: GUID_OPTIONS) as ArduCopter does."""

    def __init__(self, connection: Connection, guid_options: int) -> None:
        self.connection = connection
        self.guid_options = guid_options
        connection.subscribe(self._on_message)

    def _on_message(self, message) -> None:
        if message.get_type() == "HEARTBEAT":
            self.connection.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, mavlink.MAV_STATE_STANDBY, 3))
        elif message.get_type() == "PARAM_REQUEST_READ" and message.param_id == "GUID_OPTIONS":
            self.connection.send(mavlink.MAVLink_param_value_message(  # ArduPilot: the int as a float
                b"GUID_OPTIONS", float(self.guid_options), mavlink.MAV_PARAM_TYPE_INT32, 1, 0))


@pytest_asyncio.fixture
async def copter_link() -> AsyncIterator[tuple[Vehicle, FakeArduCopter]]:
    autopilot = await open_connection("udpin://127.0.0.1:0", identity=Identity(1, 1, mavlink.MAV_TYPE_QUADROTOR))
    port = autopilot.local_address[1]
    gcs = await open_connection(f"udpout://127.0.0.1:{port}")
    fake = FakeArduCopter(autopilot, guid_options=0)
    for _ in range(2):  # each answered with one HEARTBEAT; the second confirms the binding
        gcs.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    vehicle = await wait_vehicle(gcs, timeout=5.0)
    yield vehicle, fake
    vehicle.close()
    await gcs.close()
    await autopilot.close()


async def test_a_copter_without_thrust_as_thrust_is_refused(copter_link) -> None:
    vehicle, fake = copter_link
    with pytest.raises(FlightError, match="GUID_OPTIONS is 0: set bit 3"):
        await check_thrust_semantics("c1", vehicle, is_quad=True)
    fake.guid_options = 8 | 1
    assert await read_param(vehicle, "GUID_OPTIONS") == (9.0, mavlink.MAV_PARAM_TYPE_INT32)
    await check_thrust_semantics("c1", vehicle, is_quad=True)


async def test_the_offboard_phase_asks_an_ardupilot_copter_for_guided_nogps(copter_link) -> None:
    vehicle, _ = copter_link
    heartbeat = vehicle.heartbeat
    modes = flight_modes(heartbeat, is_quad=True)
    assert modes.offboard == "GUIDED_NOGPS"
    base, custom, _ = do_set_mode_params(heartbeat.autopilot, heartbeat.vehicle_type, modes.offboard)
    assert (base, custom) == (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 20.0)  # COPTER_MODE_GUIDED_NOGPS


async def test_an_ardupilot_copter_flies_the_guided_nogps_attitude_path_once_thrust_is_thrust(copter_link) -> None:
    vehicle, fake = copter_link
    path = setpoint_path("c1", vehicle, is_quad=True)
    assert isinstance(path, ArduCopterGuidedNoGpsAttitude)
    assert (path.modes.offboard, path.modes.hold, path.modes.land) == ("GUIDED_NOGPS", "BRAKE", "LAND")
    with pytest.raises(FlightError, match="c1: ArduPilot GUID_OPTIONS is 0"):
        await path.prepare()
    fake.guid_options = 8
    await path.prepare()
    path.open(50.0)
    assert path.is_open
    path.send(np.array([0.0] * SP_N))
    path.close()
    assert not path.is_open and path.stream is None
