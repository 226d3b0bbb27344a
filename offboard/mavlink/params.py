"""How a parameter's value sits in PARAM_VALUE's float32 (pure: no pymavlink here).

The parameter protocol carries every value as a float32. Integers are encoded two ways:

* ``bytewise`` (PX4): the integer's four bytes are copied into the float's
  (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); an INT32 of 1 reads as 1.4e-45.
* ``cast`` (ArduPilot, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST): the number is converted,
  so an INT8 of 1 is 1.0.

Floats (MAV_PARAM_TYPE_REAL32) are the same either way.
"""

from __future__ import annotations

import math
import struct
from typing import Literal

from offboard.errors import MessageError
from offboard.mavlink.messages.param import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_PARAM_TYPE_UINT8,
    MAV_PARAM_TYPE_UINT16,
    MAV_PARAM_TYPE_UINT32,
)

ParamEncoding = Literal["bytewise", "cast"]

_INTEGER_FORMATS = {
    MAV_PARAM_TYPE_UINT8: "<B",
    MAV_PARAM_TYPE_INT8: "<b",
    MAV_PARAM_TYPE_UINT16: "<H",
    MAV_PARAM_TYPE_INT16: "<h",
    MAV_PARAM_TYPE_UINT32: "<I",
    MAV_PARAM_TYPE_INT32: "<i",
}
_FLOAT = struct.Struct("<f")


def decode_param_value(wire: float, param_type: int, encoding: ParamEncoding) -> float:
    """The parameter's value from the float32 on the wire.

    Raises:
        MessageError: an unknown type, a non-finite value, or an integer that does not fit.
    """
    if param_type == MAV_PARAM_TYPE_REAL32:
        if not math.isfinite(wire):
            raise MessageError(f"parameter value {wire} is not finite")
        return float(wire)
    fmt = _INTEGER_FORMATS.get(param_type)
    if fmt is None:
        raise MessageError(f"unsupported MAV_PARAM_TYPE {param_type}")
    if encoding == "bytewise":
        raw = _FLOAT.pack(wire)
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, raw[:size])[0])
    if not (math.isfinite(wire) and float(wire).is_integer()):
        raise MessageError(f"integer parameter carries {wire!r}")
    value = int(wire)
    size = struct.calcsize(fmt)
    try:
        struct.pack(fmt, value)
    except struct.error:
        raise MessageError(f"integer parameter {value} does not fit {size} bytes") from None
    return float(value)


def encode_param_value(value: float, param_type: int, encoding: ParamEncoding) -> float:
    """The float32 to put on the wire for ``value`` of ``param_type``.

    Raises:
        MessageError: an unknown type, or an integer type given a non-integer value.
    """
    if param_type == MAV_PARAM_TYPE_REAL32:
        return float(_FLOAT.unpack(_FLOAT.pack(value))[0])
    fmt = _INTEGER_FORMATS.get(param_type)
    if fmt is None:
        raise MessageError(f"unsupported MAV_PARAM_TYPE {param_type}")
    if not (math.isfinite(value) and float(value).is_integer()):
        raise MessageError(f"integer parameter given {value!r}")
    try:
        packed = struct.pack(fmt, int(value))
    except struct.error:
        raise MessageError(f"{int(value)} does not fit MAV_PARAM_TYPE {param_type}") from None
    if encoding == "cast":
        return float(int(value))
    return float(_FLOAT.unpack(packed.ljust(4, b"\0"))[0])


__all__ = ["ParamEncoding", "decode_param_value", "encode_param_value"]
