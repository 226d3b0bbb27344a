"""The command microservice: COMMAND_LONG (#76), COMMAND_INT (#75), COMMAND_ACK (#77)."""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer

Params7 = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class CommandLong:
    """COMMAND_LONG: ``command`` (MAV_CMD) with ``params`` 1..7 for ``target``.

    Params are not validated on decoding (NaN is meaningful for some commands): the handler
    of each command judges its own.

    Attributes:
        source: the requester.
        target: the addressed component.
        command: MAV_CMD.
        params: param1..param7.
        confirmation: 0 for the first transmission, +1 for each re-send.
    """

    source: Peer
    target: Peer
    command: int
    params: Params7
    confirmation: int = 0


@dataclass(frozen=True)
class CommandInt:
    """COMMAND_INT: ``command`` with params 1..4, a MAV_FRAME and x, y (int32), z.

    Attributes:
        source, target: requester and addressed component.
        command: MAV_CMD.
        frame: MAV_FRAME of x, y, z.
        params4: param1..param4.
        x, y: int32 (degE7 or m * 1e4, by frame).
        z: float.
    """

    source: Peer
    target: Peer
    command: int
    frame: int
    params4: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @property
    def params(self) -> Params7:
        """The seven params as COMMAND_LONG would carry them (x, y, z as params 5..7)."""
        p1, p2, p3, p4 = self.params4
        return (p1, p2, p3, p4, float(self.x), float(self.y), self.z)


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK: the MAV_RESULT of ``command``, from ``source`` to the requester.

    Attributes:
        source: the component answering.
        target: the requester (target_system / target_component; 0/0 when not given).
        command: MAV_CMD answered.
        result: MAV_RESULT (validated on decoding).
    """

    source: Peer
    target: Peer
    command: int
    result: int


__all__ = ["CommandAck", "CommandInt", "CommandLong", "Params7"]
