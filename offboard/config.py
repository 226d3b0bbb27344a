"""Configuration: YAML loaded into frozen, validated dataclasses.

Every section is a frozen dataclass whose defaults are the paper's values, so ``Config()`` is
the paper's vehicle and tuning and ``config/default.yaml`` spells the same values out. The
loader is generic: it walks the dataclass type hints, refuses unknown keys and wrong types,
and every section validates its own invariants in ``__post_init__``. Errors name the file and
the dotted key. Loading is all-or-nothing: a bad file never half-applies.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml

from offboard.errors import ConfigError
from offboard.mavlink.motors import DAEMON_COMPONENT_ID

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
OUTPUT_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
"""Names of the model outputs y = [x, y, z, phi, theta, psi] (model frame, NWU/FLU)."""


def _require(condition: bool, key: str, message: str) -> None:
    """Raise a :class:`ConfigError` on ``key`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(message, key=key)


def _finite(values: tuple[float, ...] | float) -> bool:
    items = values if isinstance(values, tuple) else (values,)
    return all(math.isfinite(v) for v in items)


@dataclass(frozen=True)
class VehicleConfig:
    """Physical parameters of the quadrotor (paper Fig. 1) and its motor limits.

    Motors are numbered as in the paper: 1 front, 2 right, 3 rear, 4 left; 1 and 3 spin
    clockwise seen from above.
    """

    mass_kg: float = 4.0
    gravity_m_s2: float = 9.81
    inertia_kg_m2: tuple[float, float, float] = (0.033, 0.033, 0.066)
    arm_length_m: float = 0.5
    thrust_coefficient_n_s2: float = 2.64e-4
    drag_coefficient_n_m_s2: float = 7.5e-7
    motor_min_rpm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    motor_max_rpm: tuple[float, float, float, float] = (4500.0, 4500.0, 4500.0, 4500.0)

    def __post_init__(self) -> None:
        _require(self.mass_kg > 0 and _finite(self.mass_kg), "mass_kg", "must be positive")
        _require(self.gravity_m_s2 > 0, "gravity_m_s2", "must be positive")
        _require(
            all(i > 0 for i in self.inertia_kg_m2) and _finite(self.inertia_kg_m2),
            "inertia_kg_m2",
            "every inertia must be positive",
        )
        _require(self.arm_length_m > 0, "arm_length_m", "must be positive")
        _require(self.thrust_coefficient_n_s2 > 0, "thrust_coefficient_n_s2", "must be positive")
        _require(self.drag_coefficient_n_m_s2 > 0, "drag_coefficient_n_m_s2", "must be positive")
        _require(
            all(v >= 0 for v in self.motor_min_rpm) and _finite(self.motor_min_rpm),
            "motor_min_rpm",
            "motor speeds must be finite and >= 0",
        )
        _require(_finite(self.motor_max_rpm), "motor_max_rpm", "must be finite")
        for i, (lo, hi) in enumerate(zip(self.motor_min_rpm, self.motor_max_rpm, strict=True)):
            _require(lo < hi, "motor_max_rpm", f"motor {i + 1}: min {lo} >= max {hi}")

    @property
    def motor_min_rad_s(self) -> tuple[float, ...]:
        """Per-motor lower speed limit, rad/s."""
        return tuple(v * RPM_TO_RAD_S for v in self.motor_min_rpm)

    @property
    def motor_max_rad_s(self) -> tuple[float, ...]:
        """Per-motor upper speed limit, rad/s."""
        return tuple(v * RPM_TO_RAD_S for v in self.motor_max_rpm)


@dataclass(frozen=True)
class OutputConstraint:
    """A band ``min <= y_j <= max`` held over the whole prediction horizon.

    Angles (roll, pitch, yaw) are given in degrees, positions in metres.
    """

    output: Literal["x", "y", "z", "roll", "pitch", "yaw"]
    min: float
    max: float

    def __post_init__(self) -> None:
        _require(_finite((self.min, self.max)), "min", "bounds must be finite")
        _require(self.min < self.max, "min", f"min {self.min} >= max {self.max}")

    @property
    def index(self) -> int:
        """Index of the output in y = [x, y, z, phi, theta, psi]."""
        return OUTPUT_NAMES.index(self.output)

    @property
    def bounds_si(self) -> tuple[float, float]:
        """(min, max) in SI units (rad for angles, m for positions)."""
        scale = math.radians(1.0) if self.index >= 3 else 1.0
        return self.min * scale, self.max * scale


def _default_output_constraints() -> tuple[OutputConstraint, ...]:
    return (OutputConstraint("roll", -5.0, 5.0), OutputConstraint("pitch", -5.0, 5.0))


@dataclass(frozen=True)
class MPCConfig:
    """The condensed incremental MPC of paper eqs. 5-12.

    Attributes:
        period_s: control period Ts, s.
        prediction_horizon: N, steps.
        control_horizon: M, steps (M <= N).
        output_weights: mu for y = [x, y, z, phi, theta, psi].
        input_weights: rho for the four rotor-speed increments.
        output_constraints: fictitious bands (default roll and pitch +-5 deg).
        prediction_model: ``derived`` (linearised from the dynamics) or ``paper`` (eq. 4).
        hover_altitude_m: altitude of the linearisation point (the paper's 10 m).
        slack_weight: quadratic weight on the output-constraint slack of the relaxed QP.
        slack_linear_weight: linear (exact-penalty) weight on that slack.
        max_shifted_ticks: ticks the previous plan may be replayed before the LQR takes over.
    """

    period_s: float = 0.05
    prediction_horizon: int = 70
    control_horizon: int = 5
    output_weights: tuple[float, float, float, float, float, float] = (1, 1, 1, 0, 0, 10)
    input_weights: tuple[float, float, float, float] = (0.01, 0.01, 0.01, 0.01)
    output_constraints: tuple[OutputConstraint, ...] = field(
        default_factory=_default_output_constraints
    )
    prediction_model: Literal["derived", "paper"] = "derived"
    hover_altitude_m: float = 10.0
    slack_weight: float = 1.0e4
    slack_linear_weight: float = 1.0e3
    max_shifted_ticks: int = 4

    def __post_init__(self) -> None:
        _require(self.period_s > 0 and _finite(self.period_s), "period_s", "must be positive")
        _require(self.prediction_horizon >= 1, "prediction_horizon", "must be >= 1")
        _require(self.control_horizon >= 1, "control_horizon", "must be >= 1")
        _require(
            self.control_horizon <= self.prediction_horizon,
            "control_horizon",
            f"M = {self.control_horizon} > N = {self.prediction_horizon}",
        )
        _require(
            all(w >= 0 for w in self.output_weights) and _finite(self.output_weights),
            "output_weights",
            "weights must be finite and >= 0",
        )
        _require(
            all(w > 0 for w in self.input_weights) and _finite(self.input_weights),
            "input_weights",
            "weights must be finite and > 0",
        )
        names = [c.output for c in self.output_constraints]
        _require(len(set(names)) == len(names), "output_constraints", "duplicate output")
        _require(self.slack_weight > 0, "slack_weight", "must be positive")
        _require(self.slack_linear_weight >= 0, "slack_linear_weight", "must be >= 0")
        _require(self.max_shifted_ticks >= 0, "max_shifted_ticks", "must be >= 0")


@dataclass(frozen=True)
class SolverConfig:
    """QP backend and the checks applied to every solution.

    Attributes:
        backend: ``daqp`` (persistent dense active-set, the default) or any qpsolvers name.
        primal_tolerance: largest constraint violation accepted in a solution.
        iteration_limit: solver iteration cap.
        deadline_s: a solve slower than this counts as an overrun (ladder step 3).
    """

    backend: str = "daqp"
    primal_tolerance: float = 1.0e-6
    iteration_limit: int = 1000
    deadline_s: float = 0.025

    def __post_init__(self) -> None:
        _require(bool(self.backend), "backend", "must name a solver")
        _require(self.primal_tolerance > 0, "primal_tolerance", "must be positive")
        _require(self.iteration_limit > 0, "iteration_limit", "must be positive")
        _require(self.deadline_s > 0, "deadline_s", "must be positive")


@dataclass(frozen=True)
class EmulatorConfig:
    """The MAVLink plant emulator (``offboard-sim``): identity, rates, failsafe, true vehicle.

    Owned by the sim; the daemon never reads it. Vectors are NED (world) / FRD (body), as on
    the wire; the sim converts them to the model frame.

    Attributes:
        listen_url: ``udpin:HOST:PORT`` to listen on (port 0: ephemeral) or
            ``udpout:HOST:PORT`` to send to.
        system_id, component_id: the vehicle's MAVLink ids.
        telemetry_rate_hz: default ATTITUDE and LOCAL_POSITION_NED rate (real time), Hz.
        esc_rate_hz: default ESC_STATUS rate (real time), Hz.
        command_timeout_s: while armed, no valid motor command for this long (sim time)
            engages the command-loss failsafe, s.
        clock: ``realtime`` (wall clock) or ``lockstep`` (one state per mpc.period_s, waiting
            for the command stamped with it).
        lockstep_timeout_s: lockstep: advance without a command after this long (wall), s.
        lockstep_resend_s: lockstep: re-send the current state this often while waiting, s.
        initial: ``hover`` (level at ``initial_altitude_m``, the paper's start) or ``ground``.
        initial_altitude_m: altitude of the ``hover`` start, m.
        initial_attitude_deg: roll, pitch, yaw of the start (FRD in NED, as ATTITUDE reports
            them), deg; the paper's sections 5.4-5.5 start at roll -4, pitch 4, yaw -10.
        physics_step_s: real time: plant step (the failsafe stabiliser's period), s.
        failsafe_descent_m_s: descent speed of the failsafe landing, m/s.
        max_touchdown_speed_m_s: a touchdown faster than this is reported as a crash, m/s.
        mass_scale, inertia_scale, thrust_scale, drag_scale: true vehicle / config factors.
        motor_max_rpm: true per-motor limits (motors 1..4), RPM; ``null`` keeps vehicle's.
        motor_lag_s: first-order motor time constant, s (0: none).
        input_delay_s: delay before a command acts, s.
        wind_ned_m_s: steady wind velocity, NED, m/s.
        gust_std_m_s: random gust standard deviation per axis, m/s.
        wind_drag_n_s_m: linear drag coefficient through which wind acts, N s/m.
        gusts: scheduled pulses, each ``[at_s, duration_s, f_north_n, f_east_n, f_down_n,
            t_roll_n_m, t_pitch_n_m, t_yaw_n_m]`` (force NED, torque FRD; trailing values may
            be left out and are 0).
        noise_position_m, noise_velocity_m_s, noise_angle_deg, noise_rate_deg_s: sensor
            noise standard deviations on the reported state.
        seed: seed of the gust and noise generators.
    """

    listen_url: str = "udpin:127.0.0.1:14560"
    system_id: int = 1
    component_id: int = 1
    telemetry_rate_hz: float = 50.0
    esc_rate_hz: float = 10.0
    command_timeout_s: float = 0.5
    clock: Literal["realtime", "lockstep"] = "realtime"
    lockstep_timeout_s: float = 1.0
    lockstep_resend_s: float = 0.25
    initial: Literal["hover", "ground"] = "hover"
    initial_altitude_m: float = 10.0
    initial_attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    physics_step_s: float = 0.01
    failsafe_descent_m_s: float = 0.7
    max_touchdown_speed_m_s: float = 1.0
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    thrust_scale: float = 1.0
    drag_scale: float = 1.0
    motor_max_rpm: tuple[float, float, float, float] | None = None
    motor_lag_s: float = 0.0
    input_delay_s: float = 0.0
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0
    wind_drag_n_s_m: float = 0.3
    gusts: tuple[tuple[float, ...], ...] = ()
    noise_position_m: float = 0.0
    noise_velocity_m_s: float = 0.0
    noise_angle_deg: float = 0.0
    noise_rate_deg_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _require(
            self.listen_url.startswith(("udpin:", "udpout:")),
            "listen_url",
            "must be udpin:HOST:PORT or udpout:HOST:PORT",
        )
        _require(1 <= self.system_id <= 255, "system_id", "must be 1..255")
        _require(0 <= self.component_id <= 255, "component_id", "must be 0..255")
        for key in (
            "telemetry_rate_hz",
            "esc_rate_hz",
            "command_timeout_s",
            "lockstep_timeout_s",
            "lockstep_resend_s",
            "physics_step_s",
            "failsafe_descent_m_s",
            "max_touchdown_speed_m_s",
            "mass_scale",
            "inertia_scale",
            "thrust_scale",
            "drag_scale",
        ):
            _require(getattr(self, key) > 0, key, "must be positive")
        _require(self.initial_altitude_m > 0, "initial_altitude_m", "must be positive")
        _require(
            all(abs(a) < 90.0 for a in self.initial_attitude_deg[:2]),
            "initial_attitude_deg",
            "roll and pitch must be within +-90 deg",
        )
        for key in (
            "motor_lag_s",
            "input_delay_s",
            "gust_std_m_s",
            "wind_drag_n_s_m",
            "noise_position_m",
            "noise_velocity_m_s",
            "noise_angle_deg",
            "noise_rate_deg_s",
        ):
            _require(getattr(self, key) >= 0, key, "must be >= 0")
        _require(
            self.motor_max_rpm is None or all(v > 0 for v in self.motor_max_rpm),
            "motor_max_rpm",
            "every limit must be positive",
        )
        for i, gust in enumerate(self.gusts):
            _require(
                2 <= len(gust) <= 8 and gust[0] >= 0 and gust[1] > 0,
                f"gusts[{i}]",
                "must be [at_s >= 0, duration_s > 0, up to 3 force and 3 torque values]",
            )


@dataclass(frozen=True)
class LinkConfig:
    """The daemon's MAVLink endpoints and identity.

    Attributes:
        vehicle_url: pymavlink URL of the vehicle link (default: the emulator's port).
        gcs_url: URL on which ground stations and ``offboard mission`` reach the daemon.
        system_id, component_id: the daemon's own ids (same sysid as the vehicle, compid 191).
        vehicle_system_id, vehicle_component_id: the vehicle it commands.
        heartbeat_timeout_s: a peer is lost after this long without a HEARTBEAT.
        motor_command_autopilots: HEARTBEAT ``autopilot`` values (MAV_AUTOPILOT) of vehicles
            that take the per-motor SET_ACTUATOR_CONTROL_TARGET convention of
            offboard/mavlink/motors.py; 0 (GENERIC) is what offboard-sim reports. The daemon never
            arms or commands any other vehicle: PX4 (12) and ArduPilot (3) would read the
            controls as attitude and thrust.
    """

    vehicle_url: str = "udpout:127.0.0.1:14560"
    gcs_url: str = "udpin:127.0.0.1:14551"
    system_id: int = 1
    component_id: int = DAEMON_COMPONENT_ID
    vehicle_system_id: int = 1
    vehicle_component_id: int = 1
    heartbeat_timeout_s: float = 3.0
    motor_command_autopilots: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        for key in ("system_id", "vehicle_system_id"):
            _require(1 <= getattr(self, key) <= 255, key, "must be 1..255")
        for key in ("component_id", "vehicle_component_id"):
            _require(0 <= getattr(self, key) <= 255, key, "must be 0..255")
        _require(self.heartbeat_timeout_s > 0, "heartbeat_timeout_s", "must be positive")


@dataclass(frozen=True)
class DaemonConfig:
    """The ``offboard run`` loop.

    Attributes:
        clock: ``realtime`` (monotonic 20 Hz) or ``lockstep`` (one tick per emulator state).
        output_mode: ``actuator`` (controls normalised 0..1 of each motor's max speed) or
            ``motor_speed`` (controls in rad/s).
        motor_channels: controls[] index of motors 1..4.
        arm_on_start: arm the vehicle once its link is up.
        log_dir: where the per-run flight logs go.
        stream_rate_hz: ATTITUDE / LOCAL_POSITION_NED rate requested from the vehicle, Hz.
        telemetry_decimation: solver telemetry (DEBUG_VECT) goes out every this many ticks.
        tlog: also record every MAVLink datagram of the vehicle link in a ``.tlog``.
    """

    clock: Literal["realtime", "lockstep"] = "realtime"
    output_mode: Literal["actuator", "motor_speed"] = "actuator"
    motor_channels: tuple[int, int, int, int] = (0, 1, 2, 3)
    arm_on_start: bool = True
    log_dir: str = "/var/log/offboard"
    stream_rate_hz: float = 50.0
    telemetry_decimation: int = 1
    tlog: bool = False

    def __post_init__(self) -> None:
        _require(self.stream_rate_hz > 0, "stream_rate_hz", "must be positive")
        _require(self.telemetry_decimation >= 1, "telemetry_decimation", "must be >= 1")
        _require(
            sorted(self.motor_channels) == sorted(set(self.motor_channels))
            and all(0 <= c < 8 for c in self.motor_channels),
            "motor_channels",
            "must be four distinct indices in 0..7",
        )


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdogs and envelope of the daemon (rung 5 of the ladder).

    Attributes:
        stale_state_periods: the state is stale after this many control periods without one.
        max_tilt_deg: roll or pitch beyond this leaves the envelope.
        min_altitude_m, max_altitude_m: altitude envelope (model frame z, up).
        geofence_radius_m: horizontal distance from the origin allowed.
        max_fallback_ticks: consecutive ticks on the LQR fallback (rung 4) before the daemon
            stops commanding and hands over to the vehicle's failsafe.
        max_consecutive_overruns: consecutive control ticks that miss their period before the
            daemon hands over.
    """

    stale_state_periods: float = 3.0
    max_tilt_deg: float = 45.0
    min_altitude_m: float = -1.0
    max_altitude_m: float = 120.0
    geofence_radius_m: float = 200.0
    max_fallback_ticks: int = 40
    max_consecutive_overruns: int = 10

    def __post_init__(self) -> None:
        _require(self.max_fallback_ticks >= 1, "max_fallback_ticks", "must be >= 1")
        _require(self.max_consecutive_overruns >= 1, "max_consecutive_overruns", "must be >= 1")
        _require(self.stale_state_periods > 0, "stale_state_periods", "must be positive")
        _require(0 < self.max_tilt_deg < 90, "max_tilt_deg", "must be in (0, 90)")
        _require(self.min_altitude_m < self.max_altitude_m, "min_altitude_m", "min >= max")
        _require(self.geofence_radius_m > 0, "geofence_radius_m", "must be positive")


@dataclass(frozen=True)
class ReferenceConfig:
    """The reference the daemon flies until a mission is started.

    Attributes:
        kind: ``hold`` (hold ``position_m``), ``steps`` or ``helix`` (section 5.1).
        position_m: hold position / start of the steps, model frame (x fwd, y left, z up), m.
        yaw_deg: yaw reference, deg.
        steps: timed steps, each ``{at_s, output, value}`` (value in m or deg).
        helix_radius_m, helix_omega_rad_s, helix_climb_rate_m_s: the helix (section 5.1);
            it starts at ``position_m`` (its centre is ``helix_radius_m`` behind it in x).
        helix_start_s: flight time at which the helix starts (held before), s.
        helix_duration_s: after this long the helix holds its last point (None: never), s.
    """

    kind: Literal["hold", "steps", "helix"] = "hold"
    position_m: tuple[float, float, float] = (0.0, 0.0, 10.0)
    yaw_deg: float = 0.0
    steps: tuple[StepConfig, ...] = ()
    helix_radius_m: float = 2.0
    helix_omega_rad_s: float = 0.2
    helix_climb_rate_m_s: float = 0.2
    helix_start_s: float = 0.0
    helix_duration_s: float | None = None

    def __post_init__(self) -> None:
        _require(self.helix_radius_m >= 0, "helix_radius_m", "must be >= 0")
        _require(self.helix_start_s >= 0, "helix_start_s", "must be >= 0")
        _require(
            self.helix_duration_s is None or self.helix_duration_s > 0,
            "helix_duration_s",
            "must be positive",
        )


@dataclass(frozen=True)
class StepConfig:
    """One timed step of a ``steps`` reference."""

    at_s: float
    output: Literal["x", "y", "z", "yaw"]
    value: float

    def __post_init__(self) -> None:
        _require(self.at_s >= 0, "at_s", "must be >= 0")


@dataclass(frozen=True)
class MissionConfig:
    """The daemon's mission microservice (offboard/mission): transfer, storage and motion.

    The geofence that mission items must respect is ``safety`` (radius and altitude band).

    Attributes:
        max_items: largest mission accepted (MAV_MISSION_NO_SPACE beyond).
        storage_path: where the accepted mission is persisted (atomically).
        item_timeout_s: wait for the next item / request before retrying (QGC's 1.5 s).
        max_retries: retries of one request before the transfer is cancelled.
        cruise_speed_m_s: default horizontal speed along waypoint legs, m/s.
        max_speed_m_s: largest horizontal speed DO_CHANGE_SPEED may set, m/s.
        climb_speed_m_s, descent_speed_m_s: default vertical speeds, m/s.
        max_vertical_speed_m_s: largest vertical speed DO_CHANGE_SPEED may set, m/s.
        horizontal_accel_m_s2: peak horizontal acceleration of a leg, m/s^2 (the +-5 degree
            tilt band allows about g tan 5 deg = 0.86 m/s^2).
        vertical_accel_m_s2: peak vertical acceleration of a leg, m/s^2.
        yaw_rate_deg_s: largest yaw rate of a leg, deg/s.
        acceptance_radius_m: acceptance radius of items that give 0, m.
        land_descent_speed_m_s: vertical speed of NAV_LAND, m/s.
        current_interval_s: period of the MISSION_CURRENT stream, s.
        home_latitude_deg, home_longitude_deg: WGS-84 position of the local origin; when set,
            items in global frames are accepted and mapped to local NED (flat earth about
            home); when None, global frames get MAV_MISSION_UNSUPPORTED_FRAME.
        home_altitude_m: altitude AMSL of the local origin (for MAV_FRAME_GLOBAL), m.
    """

    max_items: int = 256
    storage_path: str = "/var/lib/offboard/mission.json"
    item_timeout_s: float = 1.5
    max_retries: int = 5
    cruise_speed_m_s: float = 2.0
    max_speed_m_s: float = 5.0
    climb_speed_m_s: float = 1.0
    descent_speed_m_s: float = 0.7
    max_vertical_speed_m_s: float = 2.0
    horizontal_accel_m_s2: float = 0.5
    vertical_accel_m_s2: float = 0.5
    yaw_rate_deg_s: float = 30.0
    acceptance_radius_m: float = 0.5
    land_descent_speed_m_s: float = 0.5
    current_interval_s: float = 1.0
    home_latitude_deg: float | None = None
    home_longitude_deg: float | None = None
    home_altitude_m: float = 0.0

    def __post_init__(self) -> None:
        _require(self.max_items >= 1, "max_items", "must be >= 1")
        _require(
            (self.home_latitude_deg is None) == (self.home_longitude_deg is None),
            "home_latitude_deg",
            "give both home_latitude_deg and home_longitude_deg, or neither",
        )
        if self.home_latitude_deg is not None and self.home_longitude_deg is not None:
            _require(
                -89.0 <= self.home_latitude_deg <= 89.0, "home_latitude_deg", "must be in +-89"
            )
            _require(
                -180.0 <= self.home_longitude_deg <= 180.0,
                "home_longitude_deg",
                "must be in +-180",
            )
        _require(_finite(self.home_altitude_m), "home_altitude_m", "must be finite")
        _require(self.max_retries >= 0, "max_retries", "must be >= 0")
        for key in (
            "item_timeout_s",
            "cruise_speed_m_s",
            "max_speed_m_s",
            "climb_speed_m_s",
            "descent_speed_m_s",
            "max_vertical_speed_m_s",
            "horizontal_accel_m_s2",
            "vertical_accel_m_s2",
            "yaw_rate_deg_s",
            "acceptance_radius_m",
            "land_descent_speed_m_s",
            "current_interval_s",
        ):
            value = getattr(self, key)
            _require(value > 0 and _finite(value), key, "must be positive and finite")
        _require(self.cruise_speed_m_s <= self.max_speed_m_s, "cruise_speed_m_s", "> max_speed_m_s")


@dataclass(frozen=True)
class PIDConfig:
    """Gains of the PID attitude and altitude stabiliser (``controller: pid``).

    The law of Castillo et al. (2004): thrust ``m (g + a_z) / (cos phi cos theta)`` with
    ``a_z`` a PID on the altitude error, and a PID per angle giving an angular acceleration
    that is multiplied by the axis inertia. Gains are per unit mass / inertia, so they are
    the coefficients of the closed-loop polynomials: ``kp`` in 1/s^2, ``ki`` in 1/s^3,
    ``kd`` in 1/s. x and y are not controlled.

    Attributes:
        altitude_gains: (kp, ki, kd) on z.
        roll_pitch_gains: (kp, ki, kd) on roll and on pitch.
        yaw_gains: (kp, ki, kd) on yaw.
        integral_limit: each integrator state (error x time) is clipped to +- this (m s or
            rad s): anti-windup (6 m s lets ki = 0.3 carry 1.8 m/s^2: a 20 % heavier vehicle).
        integral_zone_m, integral_zone_deg: an integrator accumulates only while its error
            is inside +- this zone (conditional integration: no windup during a 10 m step).
        max_vertical_accel_m_s2: the altitude PID's acceleration demand is clipped to +- this.
    """

    altitude_gains: tuple[float, float, float] = (2.25, 0.3, 3.0)
    roll_pitch_gains: tuple[float, float, float] = (100.0, 20.0, 14.0)
    yaw_gains: tuple[float, float, float] = (4.0, 0.5, 4.0)
    integral_limit: float = 6.0
    integral_zone_m: float = 1.0
    integral_zone_deg: float = 2.0
    max_vertical_accel_m_s2: float = 9.0

    def __post_init__(self) -> None:
        for key in ("altitude_gains", "roll_pitch_gains", "yaw_gains"):
            gains = getattr(self, key)
            _require(
                all(g >= 0 for g in gains) and _finite(gains) and gains[0] > 0,
                key,
                "gains must be finite and >= 0, kp > 0",
            )
        _require(self.integral_limit >= 0, "integral_limit", "must be >= 0")
        _require(self.integral_zone_m > 0, "integral_zone_m", "must be positive")
        _require(self.integral_zone_deg > 0, "integral_zone_deg", "must be positive")
        _require(self.max_vertical_accel_m_s2 > 0, "max_vertical_accel_m_s2", "must be positive")


@dataclass(frozen=True)
class BacksteppingConfig:
    """Gains of the backstepping controller of Bouabdallah and Siegwart (2005).

    Each subsystem (roll, pitch, yaw, z, x, y) is a double integrator closed by two
    backstepping steps with positive gains (alpha_1, alpha_2); the tracking errors then obey
    ``e'' + (a1 + a2) e' + (1 + a1 a2) e = 0`` (units 1/s). x and y produce virtual roll and
    pitch commands for the attitude loops.

    Attributes:
        roll_alphas, pitch_alphas, yaw_alphas, z_alphas, x_alphas, y_alphas: (alpha_1,
            alpha_2) per subsystem, 1/s.
        max_tilt_deg: virtual roll and pitch commands are clipped to +- this, deg.
        max_vertical_accel_m_s2: the z subsystem's acceleration demand is clipped to +- this.
        max_feedforward_speed_m_s, max_feedforward_accel_m_s2: reference derivatives taken
            from the preview are clipped to these (a step would otherwise look infinitely
            fast).
    """

    roll_alphas: tuple[float, float] = (10.0, 10.0)
    pitch_alphas: tuple[float, float] = (10.0, 10.0)
    yaw_alphas: tuple[float, float] = (2.0, 2.0)
    z_alphas: tuple[float, float] = (1.5, 1.5)
    x_alphas: tuple[float, float] = (0.7, 3.0)
    y_alphas: tuple[float, float] = (0.7, 3.0)
    max_tilt_deg: float = 35.0
    max_vertical_accel_m_s2: float = 12.0
    max_feedforward_speed_m_s: float = 3.0
    max_feedforward_accel_m_s2: float = 3.0

    def __post_init__(self) -> None:
        for key in (
            "roll_alphas",
            "pitch_alphas",
            "yaw_alphas",
            "z_alphas",
            "x_alphas",
            "y_alphas",
        ):
            alphas = getattr(self, key)
            _require(all(a > 0 for a in alphas) and _finite(alphas), key, "must be positive")
        _require(0 < self.max_tilt_deg < 90, "max_tilt_deg", "must be in (0, 90)")
        _require(self.max_vertical_accel_m_s2 > 0, "max_vertical_accel_m_s2", "must be positive")
        _require(self.max_feedforward_speed_m_s >= 0, "max_feedforward_speed_m_s", "must be >= 0")
        _require(self.max_feedforward_accel_m_s2 >= 0, "max_feedforward_accel_m_s2", "must be >= 0")


@dataclass(frozen=True)
class Config:
    """The whole configuration; sections default to the paper's values."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    controller: Literal["mpc", "pid", "backstepping"] = "mpc"
    pid: PIDConfig = field(default_factory=PIDConfig)
    backstepping: BacksteppingConfig = field(default_factory=BacksteppingConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)

    def replace(self, **sections: Any) -> Config:
        """A copy with whole sections replaced (validated like a loaded file)."""
        return dataclasses.replace(self, **sections)


T = TypeVar("T")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str) -> Any:
    """Convert a YAML value to the annotated type ``tp`` or raise ConfigError on ``key``."""
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _build(tp, value, key)
    if origin is Literal:
        if value not in get_args(tp):
            allowed = ", ".join(repr(a) for a in get_args(tp))
            raise ConfigError(f"{value!r} is not one of {allowed}", key=key)
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"expected a list, got {type(value).__name__}", key=key)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"expected {len(args)} values, got {len(value)}", key=key)
        return tuple(
            _convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {value!r}", key=key)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"expected an integer, got {value!r}", key=key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"expected a number, got {value!r}", key=key)
        if not math.isfinite(value):
            raise ConfigError(f"expected a finite number, got {value!r}", key=key)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {value!r}", key=key)
        return value
    raise ConfigError(f"unsupported type {_type_name(tp)}", key=key)


def _build(cls: type[T], data: Any, prefix: str) -> T:
    """Build the dataclass ``cls`` from a mapping, refusing unknown keys."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a mapping, got {type(data).__name__}", key=prefix or None)
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        key = f"{prefix}.{unknown[0]}" if prefix else str(unknown[0])
        raise ConfigError(f"unknown key (known: {', '.join(sorted(names))})", key=key)
    kwargs = {
        name: _convert(hints[name], value, f"{prefix}.{name}" if prefix else name)
        for name, value in data.items()
    }
    try:
        return cls(**kwargs)
    except ConfigError as err:
        key = f"{prefix}.{err.key}" if prefix and err.key else (err.key or prefix)
        raise ConfigError(str(err).split(": ", 1)[-1], key=key) from None
    except TypeError as err:
        raise ConfigError(str(err), key=prefix or None) from err


def config_from_mapping(data: Mapping[str, Any], source: str | None = None) -> Config:
    """Validate a parsed mapping into a :class:`Config`.

    Raises:
        ConfigError: naming ``source`` and the dotted key of the first bad value.
    """
    try:
        return _build(Config, data, "")
    except ConfigError as err:
        message = str(err).split(": ", 1)[-1] if err.key else str(err)
        raise ConfigError(message, path=source, key=err.key) from None


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a YAML config file; ``None`` gives the built-in paper defaults.

    Raises:
        ConfigError: the file cannot be read or parsed, or a value is invalid. The message
            names the file and the dotted key.
    """
    if path is None:
        return Config()
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror}", path=source) from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"invalid YAML: {err}", path=source) from err
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError("top level must be a mapping", path=source)
    return config_from_mapping(data, source)


def default_config_path() -> Path:
    """Path of ``config/default.yaml`` in the source tree."""
    return Path(__file__).resolve().parents[1] / "config" / "default.yaml"


__all__ = [
    "OUTPUT_NAMES",
    "RPM_TO_RAD_S",
    "Config",
    "MPCConfig",
    "OutputConstraint",
    "SolverConfig",
    "VehicleConfig",
    "config_from_mapping",
    "default_config_path",
    "load_config",
]
