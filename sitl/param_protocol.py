"""A vehicle's side of the MAVLink parameter protocol: PARAM_REQUEST_LIST / _READ, PARAM_SET -> PARAM_VALUE.

The table itself (names, types, ranges, defaults, wire encoding) is ``sitl.parameters``; an
accepted PARAM_SET is pushed into the model by the firmware's ``apply_params``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .parameters import decode_wire, encode_wire

if TYPE_CHECKING:
    from .firmware import Firmware


class ParamProtocol:
    """Answers one ``Firmware``'s parameter requests from its ``ParamTable``."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware

    def _param_value(self, index: int) -> mavlink.MAVLink_message:
        params = self._fw.params
        spec = params.spec(index)
        return mavlink.MAVLink_param_value_message(spec.name.encode(), encode_wire(spec, params.value(index)),
                                                   spec.mav_type, len(params), index)

    def on_request_list(self, msg: Any) -> None:
        fw = self._fw
        if fw.addressed_to_us(msg):
            for index in range(len(fw.params)):
                fw.send(self._param_value(index))

    def on_request_read(self, msg: Any) -> None:
        fw = self._fw
        if not fw.addressed_to_us(msg):
            return
        index = msg.param_index if msg.param_index >= 0 else fw.params.index(msg.param_id)
        if index is not None and 0 <= index < len(fw.params):
            fw.send(self._param_value(index))

    def on_set(self, msg: Any) -> None:
        fw = self._fw
        if not fw.addressed_to_us(msg):
            return
        index = fw.params.index(msg.param_id)
        if index is None:
            return
        spec = fw.params.spec(index)
        value = decode_wire(spec, msg.param_value, msg.param_type)
        if value is not None and fw.params.set(spec.name, value):
            fw.apply_params()
        else:
            fw.say(mavlink.MAV_SEVERITY_WARNING,
                   f"{spec.name}: value refused, range [{spec.minimum:g}, {spec.maximum:g}]")
        fw.send(self._param_value(index))
