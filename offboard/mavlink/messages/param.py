"""The parameter microservice: PARAM_REQUEST_READ (#20), PARAM_REQUEST_LIST (#21),
PARAM_VALUE (#22), PARAM_SET (#23).

A parameter travels as a float32 in ``param_value`` whatever its type. How an integer sits in
that float differs between autopilots (:mod:`offboard.mavlink.params`): PX4 copies its bytes
(``bytewise``), ArduPilot converts the number (``cast``).
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer

PARAM_ID_CHARS = 16

MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_UINT16 = 3
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ: one parameter by name (``index`` -1) or by index.

    Attributes:
        source, target: requester and addressed component.
        param_id: the name (at most 16 characters).
        index: the parameter's index, or -1 to read by name.
    """

    source: Peer
    target: Peer
    param_id: str
    index: int = -1


@dataclass(frozen=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST: every parameter, one PARAM_VALUE each."""

    source: Peer
    target: Peer


@dataclass(frozen=True)
class ParamSet:
    """PARAM_SET: write one parameter (answered with its PARAM_VALUE).

    Attributes:
        source, target: requester and addressed component.
        param_id: the name.
        value: the float32 on the wire (see the module's note on integers).
        param_type: MAV_PARAM_TYPE.
    """

    source: Peer
    target: Peer
    param_id: str
    value: float
    param_type: int


@dataclass(frozen=True)
class ParamValue:
    """PARAM_VALUE: one parameter's value.

    Attributes:
        source: the component that owns the parameter.
        param_id: the name.
        value: the float32 on the wire.
        param_type: MAV_PARAM_TYPE.
        count: how many parameters the component has.
        index: this one's index (65535 when unknown).
    """

    source: Peer
    param_id: str
    value: float
    param_type: int
    count: int
    index: int


__all__ = [
    "MAV_PARAM_TYPE_INT8",
    "MAV_PARAM_TYPE_INT16",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
    "MAV_PARAM_TYPE_UINT8",
    "MAV_PARAM_TYPE_UINT16",
    "MAV_PARAM_TYPE_UINT32",
    "PARAM_ID_CHARS",
    "ParamRequestList",
    "ParamRequestRead",
    "ParamSet",
    "ParamValue",
]
