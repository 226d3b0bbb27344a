"""SET_ACTUATOR_CONTROL_TARGET (#139): the daemon's motor commands.

The controls are carried as received: their meaning (the motor wire convention) and their
validation belong to :func:`offboard.mavlink.motors.decode_controls`.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer


@dataclass(frozen=True)
class ActuatorTarget:
    """SET_ACTUATOR_CONTROL_TARGET.

    Attributes:
        source: the commanding component.
        target: the commanded component.
        time_usec: stamp, us (by convention the state's time_boot_ms * 1000).
        group_mlx: actuator group (see :mod:`offboard.mavlink.motors`).
        controls: the 8 controls (not validated here).
    """

    source: Peer
    target: Peer
    time_usec: int
    group_mlx: int
    controls: tuple[float, ...]


__all__ = ["ActuatorTarget"]
