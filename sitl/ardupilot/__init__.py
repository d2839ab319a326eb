"""The ArduPilot personality of the bundled SITL (``formation sitl --firmware ardupilot``).

``ArduPilotFirmware`` (``sitl.ardupilot.firmware``) is a ``sitl.firmware.Firmware`` that answers
like ArduCopter / ArduRover: HEARTBEAT autopilot ARDUPILOTMEGA with their mode numbers
(``modes``), GUIDED / GUIDED_NOGPS setpoints as ArduCopter flies them (``guided``), ArduPilot's
parameter names, defaults and C-cast encoding (``params``), its arming, takeoff and GCS
failsafe.  The plant, the onboard attitude loop, the navigator and the MAVLink face are the
PX4 personality's.  docs/sitl.md, "The ArduPilot personality", lists what is modelled.
"""
