"""The tick of the pure core: compensate the state's age and the actuator delay, then control.

:class:`FlightController` is what the shells fly (the daemon, the in-process runner): a
:class:`~offboard.core.control.base.Controller` behind a
:class:`~offboard.core.control.compensation.DelayCompensator`. Each tick the caller asks
:meth:`FlightController.lead_s` how far ahead the command will act, builds the preview from
that time, and calls :meth:`FlightController.step` with the measured 12-state, its age and the
tick time; the controller sees the state carried to the command's effect time (with rotor
speeds appended when its model has them).

Time is an argument: ``now_s`` on any monotonic base the caller keeps (the daemon's monotonic
clock in real time, flight time in lockstep and in process).
"""

from __future__ import annotations

from offboard.config.schema import Config
from offboard.core.control.base import Clock, Controller, ControlResult
from offboard.core.control.compensation import MAX_LEAD_S, DelayCompensator
from offboard.core.control.factory import make_controller
from offboard.core.model import FloatArray, VehicleParams, hover_model


class FlightController:
    """A controller flying the state as it will be when its command acts.

    Args:
        controller: the control law (its state size is the compensator's).
        compensator: carries states forward and keeps the commands in flight.
    """

    def __init__(self, controller: Controller, compensator: DelayCompensator):
        self.controller = controller
        self.compensator = compensator
        self.carried_state: FloatArray | None = None
        """The state the last :meth:`step` acted on: the measured one carried to its
        command's effect time (12-state, or 16 with rotor speeds); None before a step."""

    @property
    def horizon(self) -> int:
        """Rows of preview the controller wants."""
        return self.controller.horizon

    def lead_s(self, state_age_s: float) -> float:
        """How far after the state's time the next command acts, s (age + actuator delay)."""
        return self.compensator.lead_s(state_age_s)

    def reset(
        self,
        state: FloatArray,
        u_prev_rad_s: FloatArray,
        now_s: float,
        state_age_s: float = 0.0,
    ) -> None:
        """Start from the measured 12-state ``state`` (``state_age_s`` old at ``now_s``) with
        ``u_prev_rad_s`` in force.

        The controller is reset on the state carried over the same window :meth:`step` uses,
        so the first tick's state increment spans one period, not one period plus the lead.
        """
        self.compensator.reset(u_prev_rad_s, now_s)
        state_time_s = now_s - max(state_age_s, 0.0)
        effect_time_s = state_time_s + self.compensator.lead_s(state_age_s)
        carried = self.compensator.carry(state, state_time_s, effect_time_s)
        self.controller.reset(carried, u_prev_rad_s)

    def step(
        self,
        state: FloatArray,
        preview: FloatArray,
        state_age_s: float,
        now_s: float,
        rotor_rad_s: FloatArray | None = None,
        rotor_age_s: float = 0.0,
    ) -> ControlResult:
        """One tick.

        Args:
            state: the measured 12-state (model frame) the tick answers.
            preview: N x 6 reference from ``now_s - state_age_s + lead_s(state_age_s)``.
            state_age_s: how old ``state`` is at ``now_s``, s (0 in lockstep).
            now_s: the tick time, s.
            rotor_rad_s: measured rotor speeds (ESC), rad/s, if the vehicle reports them.
            rotor_age_s: how old ``rotor_rad_s`` is at ``now_s``, s.

        Raises:
            ControlInputError: ``state`` or ``preview`` is malformed or not finite.
        """
        compensator = self.compensator
        if rotor_rad_s is not None:
            compensator.measured_rotors(rotor_rad_s, now_s - rotor_age_s)
        state_time_s = now_s - max(state_age_s, 0.0)
        effect_time_s = state_time_s + compensator.lead_s(state_age_s)
        carried = compensator.carry(state, state_time_s, effect_time_s)
        self.carried_state = carried
        result = self.controller.step(carried, preview)
        compensator.record(result.u, now_s)
        return result


def make_flight_controller(
    config: Config, clock: Clock, controller: Controller | None = None
) -> FlightController:
    """The controller ``config`` selects behind the compensation ``config.mpc`` describes.

    The delay and rotor-lag estimates are the MPC's (``mpc.actuator_delay_s``,
    ``mpc.motor_time_constant_s``); the baselines fly the measured state as published.
    ``clock`` (monotonic seconds) times the MPC's solves; ``controller`` replaces the one
    ``config`` selects (a scripted one in tests: its state size must be the compensator's).
    """
    params = VehicleParams.from_config(config.vehicle)
    mpc = config.mpc
    is_mpc = config.controller == "mpc"
    lag_s = mpc.motor_time_constant_s if is_mpc else 0.0
    delay_s = mpc.actuator_delay_s if is_mpc else 0.0
    model = hover_model(params, mpc.hover_altitude_m, lag_s)
    # The baselines are not carried at all (not even over the state's age): lead 0.
    max_lead_s = MAX_LEAD_S if is_mpc else 0.0
    compensator = DelayCompensator(model, delay_s, mpc.period_s, max_lead_s)
    law = controller if controller is not None else make_controller(config, clock)
    return FlightController(law, compensator)


__all__ = ["FlightController", "make_flight_controller"]
