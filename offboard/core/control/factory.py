"""Build the controller the configuration selects (``controller: mpc | pid | backstepping``)."""

from __future__ import annotations

from offboard.config.schema import Config
from offboard.core.control.backstepping import Backstepping
from offboard.core.control.base import Clock, Controller
from offboard.core.control.mpc import MPC
from offboard.core.control.pid import PIDStabiliser


def make_controller(config: Config, clock: Clock) -> Controller:
    """A fresh controller of the kind ``config.controller`` names, built from ``config``.

    ``clock`` (monotonic seconds) times the MPC's solves against their deadline.
    """
    if config.controller == "pid":
        return PIDStabiliser(config)
    if config.controller == "backstepping":
        return Backstepping(config)
    return MPC(config, clock=clock)


__all__ = ["make_controller"]
