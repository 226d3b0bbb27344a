"""The emulator's configuration: owned by the simulator, read from its own file.

``offboard-sim serve`` reads two files: the flight config (``--config``, what the vehicle is:
``vehicle``, ``mpc.period_s``, ``daemon.motor_channels``; the same file the daemon reads) and
this emulator config (``--emulator-config``, how the simulated vehicle differs from it and
how the emulator behaves). The flight schema has no emulator section and refuses the key; a
SITL setup writes the two files side by side (:func:`offboard_tools.sitl.write_config`).

The file holds the :class:`EmulatorConfig` fields at top level; ``sim/emulator.yaml`` (package
data) spells out the defaults. Every number declares its physical range with the flight
config's machinery (:mod:`offboard.config.declare`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from offboard.config.declare import Section, bounds, parse, positive, require
from offboard.config.loader import load_file, package_file
from offboard.errors import LinkError
from offboard.io.link_url import SERVER_FORMS, parse_link_url

DEFAULT_EMULATOR_CONFIG_NAME = "emulator.yaml"
"""The shipped emulator defaults, package data of :mod:`sim`."""

SCALE = bounds(0.1, 10.0)
"""Range of a true-vehicle / config factor: a tenth to ten times the configured value."""
RATE_HZ = bounds(0.1, 1000.0, "Hz")
"""Range of a telemetry stream rate."""
DELAY_S = bounds(0.0, 1.0, "s")
"""Range of an actuator delay or time constant: a second is already far beyond any motor."""
GUST_LIMIT = bounds(-10_000.0, 10_000.0, "s, N or N m")
"""Range of every value of a gust row (times, forces, torques); the row is checked further."""
LOSS = bounds(0.0, 0.9)
"""Range of a datagram loss fraction: beyond 0.9 nothing flies, only the failsafe is tested."""
JITTER_S = bounds(0.0, 0.5, "s")
"""Range of a datagram delay jitter: up to ten control periods."""
MAX_GUST_TIME_S = 86_400.0
"""Latest start and longest duration of a scheduled gust, s: one day."""
FAILURE_LIMIT = bounds(0.0, MAX_GUST_TIME_S, "motor number or s")
"""Range of every value of a motor-failure row (motor 1..4, at_s); the row is checked further."""
MOTORS = (1, 2, 3, 4)
"""The motor numbers a failure may name (1 front, 2 right, 3 rear, 4 left)."""


@dataclass(frozen=True)
class EmulatorConfig(Section):
    """The MAVLink plant emulator (``offboard-sim``): identity, rates, failsafe, true vehicle.

    Vectors are NED (world) / FRD (body), as on the wire; the sim converts them to the model
    frame.

    Attributes:
        listen_url: ``udpin:HOST:PORT`` to listen on (port 0: ephemeral),
            ``udpout:HOST:PORT`` to send to, ``tcpin:HOST:PORT`` to serve one TCP client,
            ``pty:[BAUD]`` to serve on a new pty pair, ``serial:DEVICE:BAUD`` to serve on a
            serial device (see :mod:`sim.stream_links`).
        system_id, component_id: the vehicle's MAVLink ids (1..255, 0..255).
        telemetry_rate_hz: default ATTITUDE and LOCAL_POSITION_NED rate (real time), Hz
            (0.1..1000).
        esc_rate_hz: default ESC_STATUS rate (real time), Hz (0.1..1000).
        command_timeout_s: while armed and following offboard commands, no valid motor
            command for this long (sim time) engages the command-loss failsafe; a longer
            gap also ends the command stream that arming needs, s (0.01..10: a failsafe that
            waits longer than 10 s is no failsafe).
        arm_stream_s: arming (and switching back to offboard) needs a live offboard command
            stream: valid motor commands addressed to the vehicle, disarmed ones included,
            with no gap longer than ``command_timeout_s``, for at least this long (sim
            time), as PX4 wants a setpoint stream before OFFBOARD, s (0..10; 0: one valid
            command within ``command_timeout_s`` is enough).
        clock: ``realtime`` (wall clock) or ``lockstep`` (one state per mpc.period_s, waiting
            for the command stamped with it).
        lockstep_timeout_s: lockstep: advance without a command after this long (wall), s
            (0.001..600: tests use milliseconds, a debugger session minutes).
        lockstep_resend_s: lockstep: re-send the current state this often while waiting, s
            (0.001..60).
        initial: ``hover`` (level at ``initial_altitude_m``, the paper's start) or ``ground``.
        initial_altitude_m: altitude of the ``hover`` start, m ((0, 20 000]).
        initial_attitude_deg: roll, pitch, yaw of the start (FRD in NED, as ATTITUDE reports
            them), deg; the paper's sections 5.4-5.5 start at roll -4, pitch 4, yaw -10.
            Roll and pitch within +-90 (exclusive), yaw within +-180.
        physics_step_s: real time: plant step (the failsafe stabiliser's period), s
            (0.0001..0.1: 10 kHz to 10 Hz).
        failsafe_descent_m_s: descent speed of the failsafe landing, m/s ((0, 10]).
        land_descent_m_s: descent speed of a landing asked for with MAV_CMD_NAV_LAND, m/s
            ((0, 10]).
        max_touchdown_speed_m_s: a touchdown faster than this is a crash: reported, the
            vehicle disarms and shows CRASHED until it is armed again, m/s ((0, 20]).
        mass_scale, inertia_scale, thrust_scale, drag_scale: true vehicle / config factors
            (0.1..10).
        motor_max_rpm: true per-motor limits (motors 1..4), RPM ((0, 100 000]); ``null``
            keeps the vehicle's.
        motor_failures: injected faults, each ``[motor, at_s]``: from plant time ``at_s``
            motor ``motor`` (1..4, an integer) produces no thrust (its speed limit drops to
            0); at_s 0..1 day.
        motor_lag_s: first-order motor time constant, s (0: none; 0..1).
        input_delay_s: delay before a command acts, s (0..1).
        wind_ned_m_s: steady wind velocity, NED, m/s (+-50 each: a storm).
        gust_std_m_s: random gust standard deviation per axis, m/s (0..20).
        wind_drag_n_s_m: linear drag coefficient through which wind acts, N s/m (0..100).
        gusts: scheduled pulses, each ``[at_s, duration_s, f_north_n, f_east_n, f_down_n,
            t_roll_n_m, t_pitch_n_m, t_yaw_n_m]`` (force NED, torque FRD; trailing values may
            be left out and are 0); at_s 0..1 day, duration (0, 1 day], forces and torques
            within +-10 000 N and N m.
        noise_position_m, noise_velocity_m_s, noise_angle_deg, noise_rate_deg_s: sensor
            noise standard deviations on the reported state (0..10 m, 0..10 m/s, 0..30 deg,
            0..360 deg/s: beyond these the state is noise).
        seed: seed of the gust and noise generators (0..2^32 - 1).
        link_loss: real time and lockstep: probability that a datagram the emulator sends
            (downlink: telemetry to the daemon) is dropped (0..0.9).
        link_jitter_max_s: real time only: a downlink datagram not dropped is delayed by a
            uniform random 0..this, s (0..0.5); order is kept (no reordering). Lockstep has
            no wall-clock timing to disturb and refuses a jitter > 0.
        uplink_loss, uplink_jitter_max_s: the same for datagrams received (commands in).
        link_seed: seed of the link-fault draws (0..2^32 - 1; the uplink draws from
            ``link_seed + 1``).
        autopilot: the personality (:mod:`sim.autopilots`): ``generic`` (per-motor
            commands, the default), ``px4`` or ``ardupilot`` (SET_ATTITUDE_TARGET body
            rates and thrust through an inner rate loop; their physics step is at most
            2.5 ms whatever ``physics_step_s`` says).
        params: initial values of the personality's parameters, each ``NAME=VALUE`` (e.g.
            ``COM_OF_LOSS_T=0.5``); an unknown name or an illegal value is refused when the
            vehicle is built (naming it).
    """

    listen_url: str = "udpin:127.0.0.1:14560"
    system_id: int = field(default=1, metadata=bounds(1, 255))
    component_id: int = field(default=1, metadata=bounds(0, 255))
    telemetry_rate_hz: float = field(default=50.0, metadata=RATE_HZ)
    esc_rate_hz: float = field(default=10.0, metadata=RATE_HZ)
    command_timeout_s: float = field(default=0.5, metadata=bounds(0.01, 10.0, "s"))
    arm_stream_s: float = field(default=0.5, metadata=bounds(0.0, 10.0, "s"))
    clock: Literal["realtime", "lockstep"] = "realtime"
    lockstep_timeout_s: float = field(default=1.0, metadata=bounds(0.001, 600.0, "s"))
    lockstep_resend_s: float = field(default=0.25, metadata=bounds(0.001, 60.0, "s"))
    initial: Literal["hover", "ground"] = "hover"
    initial_altitude_m: float = field(default=10.0, metadata=positive(20_000.0, "m"))
    initial_attitude_deg: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata=bounds(-180.0, 180.0, "deg")
    )
    physics_step_s: float = field(default=0.01, metadata=bounds(0.0001, 0.1, "s"))
    failsafe_descent_m_s: float = field(default=0.7, metadata=positive(10.0, "m/s"))
    land_descent_m_s: float = field(default=0.7, metadata=positive(10.0, "m/s"))
    max_touchdown_speed_m_s: float = field(default=1.0, metadata=positive(20.0, "m/s"))
    mass_scale: float = field(default=1.0, metadata=SCALE)
    inertia_scale: float = field(default=1.0, metadata=SCALE)
    thrust_scale: float = field(default=1.0, metadata=SCALE)
    drag_scale: float = field(default=1.0, metadata=SCALE)
    motor_max_rpm: tuple[float, float, float, float] | None = field(
        default=None, metadata=positive(100_000.0, "RPM")
    )
    motor_failures: tuple[tuple[int, float], ...] = field(default=(), metadata=FAILURE_LIMIT)
    motor_lag_s: float = field(default=0.0, metadata=DELAY_S)
    input_delay_s: float = field(default=0.0, metadata=DELAY_S)
    wind_ned_m_s: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata=bounds(-50.0, 50.0, "m/s")
    )
    gust_std_m_s: float = field(default=0.0, metadata=bounds(0.0, 20.0, "m/s"))
    wind_drag_n_s_m: float = field(default=0.3, metadata=bounds(0.0, 100.0, "N s/m"))
    gusts: tuple[tuple[float, ...], ...] = field(default=(), metadata=GUST_LIMIT)
    noise_position_m: float = field(default=0.0, metadata=bounds(0.0, 10.0, "m"))
    noise_velocity_m_s: float = field(default=0.0, metadata=bounds(0.0, 10.0, "m/s"))
    noise_angle_deg: float = field(default=0.0, metadata=bounds(0.0, 30.0, "deg"))
    noise_rate_deg_s: float = field(default=0.0, metadata=bounds(0.0, 360.0, "deg/s"))
    seed: int = field(default=0, metadata=bounds(0, 2**32 - 1))
    link_loss: float = field(default=0.0, metadata=LOSS)
    link_jitter_max_s: float = field(default=0.0, metadata=JITTER_S)
    uplink_loss: float = field(default=0.0, metadata=LOSS)
    uplink_jitter_max_s: float = field(default=0.0, metadata=JITTER_S)
    link_seed: int = field(default=0, metadata=bounds(0, 2**32 - 1))
    autopilot: Literal["generic", "px4", "ardupilot"] = "generic"
    params: tuple[str, ...] = ()

    def check(self) -> None:
        """The URL's direction, a start attitude short of vertical, the gust rows' shape,
        the motor-failure rows' motor numbers, no link jitter in lockstep, NAME=VALUE
        parameter texts (the names and values are the personality's to check)."""
        try:
            parse_link_url(self.listen_url, SERVER_FORMS)
            url_error = ""
        except LinkError as err:
            url_error = str(err)
        require(not url_error, "listen_url", url_error)
        require(
            all(abs(a) < 90.0 for a in self.initial_attitude_deg[:2]),
            "initial_attitude_deg",
            "roll and pitch must be within +-90 deg",
        )
        for key in ("link_jitter_max_s", "uplink_jitter_max_s"):
            require(
                self.clock == "realtime" or getattr(self, key) == 0.0,
                key,
                "must be 0 in lockstep (no wall-clock timing to disturb; loss works there)",
            )
        for i, gust in enumerate(self.gusts):
            require(
                2 <= len(gust) <= 8
                and 0 <= gust[0] <= MAX_GUST_TIME_S
                and 0 < gust[1] <= MAX_GUST_TIME_S,
                f"gusts[{i}]",
                "must be [at_s in [0, 86400], duration_s in (0, 86400], up to 3 force (N)"
                " and 3 torque (N m) values]",
            )
        for i, text in enumerate(self.params):
            require("=" in text, f"params[{i}]", f"must be NAME=VALUE, got {text!r}")
        for i, failure in enumerate(self.motor_failures):
            require(
                len(failure) == 2 and failure[0] in MOTORS and float(failure[0]).is_integer(),
                f"motor_failures[{i}]",
                "must be [motor 1..4, at_s in [0, 86400]]",
            )


def emulator_config_from_mapping(
    data: Mapping[str, Any], source: str | None = None
) -> EmulatorConfig:
    """Validate a parsed mapping into an :class:`EmulatorConfig`.

    Raises:
        ConfigError: naming ``source`` and the dotted key of the first bad value.
    """
    return parse(EmulatorConfig, data, source)


def load_emulator_config(path: str | Path | None = None) -> EmulatorConfig:
    """Load and validate an emulator YAML file; ``None`` gives the built-in defaults.

    Raises:
        ConfigError: the file cannot be read or parsed, or a value is invalid (naming the
            file and the key).
    """
    if path is None:
        return EmulatorConfig()
    return load_file(EmulatorConfig, path)


def default_emulator_config_path() -> Path:
    """Path of the shipped ``sim/emulator.yaml`` (package data, equal to the defaults).

    Raises:
        ConfigError: the package is installed in a form without files on disk (a zip).
    """
    return package_file("sim", DEFAULT_EMULATOR_CONFIG_NAME)


__all__ = [
    "EmulatorConfig",
    "default_emulator_config_path",
    "emulator_config_from_mapping",
    "load_emulator_config",
]
