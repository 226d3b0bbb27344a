"""The flight configuration's schema: frozen dataclasses with declared physical ranges.

Pure: no file, clock or OS access (the YAML file is read by :mod:`offboard.config.loader`);
modules of ``offboard.core`` import their sections from here.

Every section is a frozen dataclass whose defaults are the product's: the paper's vehicle
and loop with the MPC tuned as the flight profile, so ``Config()`` is what ``offboard run``
flies and the shipped ``offboard/config/default.yaml`` spells the same values out;
:func:`profile_config` ``("paper")`` is the paper's own tuning. Every number declares its
physical range and unit in its field metadata
(:func:`offboard.config.declare.bounds`); one generic validator checks them when a section is
built (from a file or in code), and only the cross-field rules (M <= N, min < max, ...) are
written out, in each section's ``check``. The ranges are generous physical envelopes, not
tuning advice: they refuse typos and absurd values (1e308 s, a negative mass), nothing a
real vehicle could use.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from offboard.config.declare import Section, bounds, parse, positive, require
from offboard.errors import ConfigError
from offboard.mavlink.motors import DAEMON_COMPONENT_ID
from offboard.mavlink.signing import ALLOWABLE_UNSIGNED, DEFAULT_ALLOW_UNSIGNED

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
OUTPUT_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")
"""Names of the model outputs y = [x, y, z, phi, theta, psi] (model frame, NWU/FLU)."""

MAX_RPM = 100_000.0
"""Largest motor speed accepted anywhere, RPM (small racing motors reach about 50 000)."""
MAX_FLIGHT_TIME_S = 86_400.0
"""Largest time of a flight event (reference step, helix start), s: one day."""
MAX_DISTANCE_M = 100_000.0
"""Largest position coordinate, m (100 km: well beyond any geofence)."""
IDS = bounds(1, 255)
"""MAVLink system ids (0 is the broadcast address)."""
COMPONENT_IDS = bounds(0, 255)
"""MAVLink component ids (uint8)."""


OutputModeSetting = Literal["auto", "actuator", "motor_speed", "attitude_rate"]
"""``daemon.output_mode``: ``auto`` or an output mode."""


@dataclass(frozen=True)
class VehicleConfig(Section):
    """Physical parameters of the quadrotor (paper Fig. 1) and its motor limits.

    Motors are numbered as in the paper: 1 front, 2 right, 3 rear, 4 left; 1 and 3 spin
    clockwise seen from above.

    Ranges: masses 0.01..1000 kg (a micro drone to a heavy-lift multicopter), gravity
    0.1..30 m/s^2 (small moons to Jupiter), inertias 1e-6..1000 kg m^2, arms 0.01..10 m,
    rotor coefficients up to 1 (in N s^2 and N m s^2: props of any size), speeds 0..100 000
    RPM.
    """

    mass_kg: float = field(default=4.0, metadata=bounds(0.01, 1000.0, "kg"))
    gravity_m_s2: float = field(default=9.81, metadata=bounds(0.1, 30.0, "m/s^2"))
    inertia_kg_m2: tuple[float, float, float] = field(
        default=(0.033, 0.033, 0.066), metadata=bounds(1e-6, 1000.0, "kg m^2")
    )
    arm_length_m: float = field(default=0.5, metadata=bounds(0.01, 10.0, "m"))
    thrust_coefficient_n_s2: float = field(default=2.64e-4, metadata=positive(1.0, "N s^2"))
    drag_coefficient_n_m_s2: float = field(default=7.5e-7, metadata=positive(1.0, "N m s^2"))
    motor_min_rpm: tuple[float, float, float, float] = field(
        default=(0.0, 0.0, 0.0, 0.0), metadata=bounds(0.0, MAX_RPM, "RPM")
    )
    motor_max_rpm: tuple[float, float, float, float] = field(
        default=(4500.0, 4500.0, 4500.0, 4500.0), metadata=positive(MAX_RPM, "RPM")
    )

    def check(self) -> None:
        """Each motor's minimum speed is below its maximum."""
        for i, (lo, hi) in enumerate(zip(self.motor_min_rpm, self.motor_max_rpm, strict=True)):
            require(lo < hi, "motor_max_rpm", f"motor {i + 1}: min {lo} >= max {hi}")

    @property
    def motor_min_rad_s(self) -> tuple[float, ...]:
        """Per-motor lower speed limit, rad/s."""
        return tuple(v * RPM_TO_RAD_S for v in self.motor_min_rpm)

    @property
    def motor_max_rad_s(self) -> tuple[float, ...]:
        """Per-motor upper speed limit, rad/s."""
        return tuple(v * RPM_TO_RAD_S for v in self.motor_max_rpm)


@dataclass(frozen=True)
class OutputConstraint(Section):
    """A band ``min <= y_j <= max`` held over the whole prediction horizon.

    Angles (roll, pitch, yaw) are given in degrees, positions in metres; either bound within
    +-100 000 (m or deg).
    """

    output: Literal["x", "y", "z", "roll", "pitch", "yaw"]
    min: float = field(metadata=bounds(-MAX_DISTANCE_M, MAX_DISTANCE_M, "m or deg"))
    max: float = field(metadata=bounds(-MAX_DISTANCE_M, MAX_DISTANCE_M, "m or deg"))

    def check(self) -> None:
        """The band is not empty."""
        require(self.min < self.max, "min", f"min {self.min} >= max {self.max}")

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
class MPCConfig(Section):
    """The condensed incremental MPC of paper eqs. 5-12.

    The defaults are the flight profile (README, 'Flight profile'), chosen by the robustness
    study ``offboard-sim experiment margins`` (survival first, then the tracking targets;
    13 of 13 of issue 11's targets pass):

    * move blocking, ``move_steps`` (0, 2, 4, 8, 16): the M = 5 moves spread over 0.8 s
      instead of the first 0.25 s. With moves one step apart the plan holds its last input
      for the rest of the horizon, so it cannot plan the braking of a step: the 10 m step
      overshot 5.4 % and settled (2 %) in 9.45 s at best, and every faster tuning tried
      (rho / mu_xy below 105, M = 6..10, N, tilt or tilt-rate weights) lost the 60 + 60 ms
      step with 0.7 x estimates. Blocked, it overshoots 3.4 % and settles in 8.1 s.
    * ``translation_increment_gain`` 0.4: blocked moves alone let 2.5 x more sensor noise
      into the helix (5.9 cm of x error against 2.3 cm; the 20 + 30 ms + noise + mass 1.1 x
      helix 8-18 cm RMS against the 5 cm target, whatever rho or mu). The increment
      observer takes 0.4 of the measured x, y, z increment and 0.6 of the model's
      prediction of it: 2.4 cm there. 0.6 passed the screening too; 0.5 and 0.7 lost the
      40 + 40 ms + noise + mass 1.3 x + inertia 1.4 x step at one estimate, and 0.3 settles
      the example step in 12.2 s (> 12 s).
    * rho = 1000 with mu_x = mu_y = 25 (ratio 40): mu_xy 20 lost the step at 60 ms of delay
      with 1.3 x estimates, 30 the 40 + 40 ms combination at 0.7 x (observer gain 0.5).
    * mu_z = 3000, yaw 10: the nominal helix is tracked to 1.35 mm RMS.
    * no roll/pitch outputs (output weights 0, rate_weights 0): no tilt or tilt-rate
      weight tried (10 .. 3000) helped: each slowed the step or raised the helix RMS.
    * N = 90: N = 70 or 80 overshoot 7-11 %, N = 100 and more let more noise into the
      helix (measured with moves one step apart).
    * actuator_delay_s = motor_time_constant_s = 0.01: small on purpose. The study flies
      every perturbation with the estimates at 0.7..1.3 x the truth; with the fixed
      estimates whatever the truth, over-estimating hurts more than under-estimating.
      Set them to your vehicle's figures.

    The paper's own values are the ``paper`` profile (:data:`PROFILES`).

    Attributes:
        period_s: control period Ts, s (1 ms .. 1 s: 1 kHz down to 1 Hz).
        prediction_horizon: N, steps (1..1000).
        control_horizon: M, steps (1..1000, M <= N).
        output_weights: mu for y = [x, y, z, phi, theta, psi] (0..1e6 each).
        rate_weights: mu for roll and pitch rates (0..1e6 each; reference zero): any > 0
            adds them as outputs of the prediction (damping of the attitude loop).
        input_weights: rho for the four rotor-speed increments ((0, 1e6] each).
        output_constraints: fictitious bands (default roll and pitch +-5 deg).
        prediction_model: ``derived`` (linearised from the dynamics) or ``paper`` (eq. 4).
        hover_altitude_m: altitude of the linearisation point (the paper's 10 m), m
            (-1000..20 000, as the altitude envelope).
        slack_weight: quadratic weight on the output-constraint slack of the relaxed QP
            ((0, 1e12]).
        slack_linear_weight: linear (exact-penalty) weight on that slack (0..1e12).
        max_shifted_ticks: ticks the previous plan may be replayed before the LQR takes over
            (0..1000).
        actuator_delay_s: estimated time from sending a command to its effect on the rotors
            (link, autopilot, ESC), s (0..0.5); the state is carried over it and over its own
            age before each solve.
        motor_time_constant_s: estimated first-order rotor lag tau, s (0..0.5); > 0 makes
            rotor speeds states of the prediction model (16 states, ``derived`` model only).
        schedule_input_matrix: re-linearise B at the last applied rotor speeds each tick (B
            scaled column-wise by W / W_hover; the 12-state model only: with rotor states
            the rotor-to-body coupling sits in A, which is not rescheduled).
        move_steps: the step of the prediction (0: this tick) at which each of the M moves
            is made, the input held in between (move blocking); strictly increasing from 0,
            each 0..1000 steps, the M-th < N. M smaller than their number takes the first M,
            larger continues one step apart after the last; ``[]``: every move one step
            apart (0 .. M - 1, the paper's).
        translation_increment_gain: g in (0, 1]: the state increment Delta x the MPC feeds
            on has its translational part (x, y, z and their rates) blended as g times the
            measured increment plus 1 - g times the model's A Delta x(k-1) + B Delta u(k-1)
            (a fixed-gain observer of the increment: differencing white sensor noise
            doubles its power, and the prediction carries an increment on for N steps).
            The attitude part stays measured (its lag costs delay margin). Still offset
            free: at rest both increments are zero. 1: the measured increment (the paper's).
    """

    period_s: float = field(default=0.05, metadata=bounds(0.001, 1.0, "s"))
    prediction_horizon: int = field(default=90, metadata=bounds(1, 1000, "steps"))
    control_horizon: int = field(default=5, metadata=bounds(1, 1000, "steps"))
    output_weights: tuple[float, float, float, float, float, float] = field(
        default=(25.0, 25.0, 3000, 0, 0, 10), metadata=bounds(0.0, 1e6)
    )
    rate_weights: tuple[float, float] = field(default=(0.0, 0.0), metadata=bounds(0.0, 1e6))
    input_weights: tuple[float, float, float, float] = field(
        default=(1000.0, 1000.0, 1000.0, 1000.0), metadata=positive(1e6)
    )
    output_constraints: tuple[OutputConstraint, ...] = field(
        default_factory=_default_output_constraints
    )
    prediction_model: Literal["derived", "paper"] = "derived"
    hover_altitude_m: float = field(default=10.0, metadata=bounds(-1000.0, 20_000.0, "m"))
    slack_weight: float = field(default=1.0e4, metadata=positive(1e12))
    slack_linear_weight: float = field(default=1.0e3, metadata=bounds(0.0, 1e12))
    max_shifted_ticks: int = field(default=4, metadata=bounds(0, 1000, "ticks"))
    actuator_delay_s: float = field(default=0.01, metadata=bounds(0.0, 0.5, "s"))
    motor_time_constant_s: float = field(default=0.01, metadata=bounds(0.0, 0.5, "s"))
    schedule_input_matrix: bool = False
    move_steps: tuple[int, ...] = field(default=(0, 2, 4, 8, 16), metadata=bounds(0, 1000, "steps"))
    translation_increment_gain: float = field(default=0.4, metadata=positive(1.0))

    @property
    def move_schedule(self) -> tuple[int, ...]:
        """The step (0: this tick) of each of the M moves: the first M of ``move_steps``,
        continued one step apart past its last (``()``: 0, 1, .., M - 1)."""
        steps = list(self.move_steps[: self.control_horizon])
        while len(steps) < self.control_horizon:
            steps.append(steps[-1] + 1 if steps else 0)
        return tuple(steps)

    def check(self) -> None:
        """M <= N; moves from step 0, increasing, within N; one band per output; rotor
        states only on the derived model."""
        require(
            not self.schedule_input_matrix or self.motor_time_constant_s == 0.0,
            "schedule_input_matrix",
            "needs the 12-state model (motor_time_constant_s: 0)",
        )
        require(
            self.prediction_model == "derived" or self.motor_time_constant_s == 0.0,
            "motor_time_constant_s",
            "rotor states need the derived prediction model (the paper's is 12-state)",
        )
        require(
            self.control_horizon <= self.prediction_horizon,
            "control_horizon",
            f"M = {self.control_horizon} > N = {self.prediction_horizon}",
        )
        steps = self.move_steps
        require(not steps or steps[0] == 0, "move_steps", "the first move is at step 0")
        require(
            all(a < b for a, b in itertools.pairwise(steps)),
            "move_steps",
            "steps must increase",
        )
        last = self.move_schedule[-1]
        require(
            last < self.prediction_horizon,
            "move_steps",
            f"move at step {last} >= N = {self.prediction_horizon}",
        )
        names = [c.output for c in self.output_constraints]
        require(len(set(names)) == len(names), "output_constraints", "duplicate output")


@dataclass(frozen=True)
class SolverConfig(Section):
    """QP backend and the checks applied to every solution.

    Attributes:
        backend: ``daqp`` (persistent dense active-set, the default) or any qpsolvers name.
        primal_tolerance: largest constraint violation accepted in a solution (1e-15..1).
        iteration_limit: solver iteration cap (1..10 000 000).
        deadline_s: a solve slower than this counts as an overrun (ladder step 3), s
            ((0, 1]: no control period is longer than 1 s).
    """

    backend: str = "daqp"
    primal_tolerance: float = field(default=1.0e-6, metadata=bounds(1e-15, 1.0))
    iteration_limit: int = field(default=1000, metadata=bounds(1, 10_000_000))
    deadline_s: float = field(default=0.025, metadata=positive(1.0, "s"))

    def check(self) -> None:
        """A backend is named."""
        require(bool(self.backend), "backend", "must name a solver")


@dataclass(frozen=True)
class SigningConfig(Section):
    """MAVLink 2 signing on one link (``link.gcs_signing`` / ``link.vehicle_signing``).

    With it, everything the link sends is signed, and it receives only frames signed with
    the key and newer than the last of their stream (no replay), except the message types
    of ``allow_unsigned`` (offboard/mavlink/signing.py, offboard/io/link_signing.py).

    Attributes:
        key_file: the secret key: a file holding 64 hex characters (32 bytes; ``offboard
            signing keygen``) or 32 raw bytes, owned by the daemon's user and readable by
            nobody else (mode 0600 or 0400: checked at start).
        allow_unsigned: message types accepted unsigned, among RADIO_STATUS, RADIO and
            ADSB_VEHICLE (those a radio or a traffic receiver injects and that the daemon
            never acts on); default RADIO_STATUS; ``[]``: none.
        timestamp_file: where the signing timestamps are kept across restarts (ours and
            each peer's last: a replay after a restart is refused); null: ``signing-gcs.json``
            / ``signing-vehicle.json`` beside ``mission.storage_path``.
        link_id: the link id we sign with (0..255).
    """

    key_file: str = ""
    allow_unsigned: tuple[str, ...] = DEFAULT_ALLOW_UNSIGNED
    timestamp_file: str | None = None
    link_id: int = field(default=0, metadata=bounds(0, 255))

    def check(self) -> None:
        """A key file is named; the allow-list holds only allowable message types, once."""
        require(bool(self.key_file), "key_file", "name the key file (offboard signing keygen)")
        for name in self.allow_unsigned:
            known = ", ".join(ALLOWABLE_UNSIGNED)
            require(
                name in ALLOWABLE_UNSIGNED,
                "allow_unsigned",
                f"{name!r} may not be accepted unsigned (allowable: {known})",
            )
        require(
            len(set(self.allow_unsigned)) == len(self.allow_unsigned),
            "allow_unsigned",
            "lists a message twice",
        )
        require(self.timestamp_file != "", "timestamp_file", "empty (null: the default)")


@dataclass(frozen=True)
class LinkConfig(Section):
    """The daemon's MAVLink endpoints and identity.

    Attributes:
        vehicle_url: URL of the vehicle link (default: the emulator's port):
            ``udpout:HOST:PORT``, ``udpin:HOST:PORT``, ``tcp:HOST:PORT`` or
            ``serial:DEVICE:BAUD`` (:mod:`offboard.io.link_url`; checked when opened).
        gcs_url: URL on which ground stations and ``offboard mission`` reach the daemon
            (the same forms), or ``none``.
        system_id, component_id: the daemon's own ids (same sysid as the vehicle, compid 191).
        vehicle_system_id, vehicle_component_id: the vehicle it commands.
        heartbeat_timeout_s: a peer is lost after this long without a HEARTBEAT, s
            (0.01..600; default 5: five missed 1 Hz heartbeats, the MAVLink heartbeat
            protocol's RF-link rule; the state stream's staleness catches a dead link first).
        motor_command_autopilots: HEARTBEAT ``autopilot`` values (MAV_AUTOPILOT, 0..255) of
            vehicles that take the per-motor SET_ACTUATOR_CONTROL_TARGET convention of
            offboard/mavlink/motors.py (the generic adapter); 0 (GENERIC) is what offboard-sim
            reports. PX4 (12) and ArduPilot (3) get their own adapters
            (offboard/core/autopilots); the daemon never arms or commands any other vehicle.
        gcs_targets: ``HOST:PORT`` ground stations the GCS link always sends to (HEARTBEAT,
            relayed telemetry, STATUSTEXT), spoken to or not, besides every peer that speaks
            to ``gcs_url``; default QGroundControl's autoconnect port 127.0.0.1:14550;
            ``[]``: none. UDP GCS links only.
        gcs_broadcast: a ``HOST:PORT`` broadcast address the GCS link also sends to
            (SO_BROADCAST, e.g. ``192.168.1.255:14550``; the GCS link must then be bound to
            that network, ``gcs_url: udpin:0.0.0.0:PORT``), or null: none.
        uid: AUTOPILOT_VERSION.uid, the installation's 64-bit id (1..2^64-1); 0: derived
            from /etc/machine-id (stable per installation; 0 if there is none).
        gcs_signing, vehicle_signing: MAVLink 2 signing on the GCS link and on the vehicle
            link (:class:`SigningConfig`); null: off (the default).
        gcs_allowed_sysids: system ids (1..255, at least one) whose missions, commands and
            parameter writes the GCS link takes (:mod:`offboard.core.authority`); default
            255 (QGroundControl, MAVProxy, ``offboard mission``) and 245 (MAVSDK). Anyone
            may read and receive telemetry.
        gcs_anyone_may_command: take missions, commands and parameter writes from any
            system id (a closed bench network only; ``gcs_allowed_sysids`` then unused).
        vehicle_bind: ``udpout`` vehicle links: ``HOST`` or ``HOST:PORT`` the socket binds
            (port 0 or none: an ephemeral one); ``auto``: the local address of the route to
            the vehicle (127.0.0.1 for a vehicle on loopback), an ephemeral port.
        vehicle_peer: ``udpin`` vehicle links: the one ``HOST:PORT`` datagrams are taken
            from (e.g. PX4 SITL's ``127.0.0.1:14580``); null: anyone (unpinned, warned at
            start). A ``udpout`` link is always pinned to its target, a TCP or serial link
            has one peer by nature.
    """

    vehicle_url: str = "udpout:127.0.0.1:14560"
    gcs_url: str = "udpin:127.0.0.1:14551"
    system_id: int = field(default=1, metadata=IDS)
    component_id: int = field(default=DAEMON_COMPONENT_ID, metadata=COMPONENT_IDS)
    vehicle_system_id: int = field(default=1, metadata=IDS)
    vehicle_component_id: int = field(default=1, metadata=COMPONENT_IDS)
    heartbeat_timeout_s: float = field(default=5.0, metadata=bounds(0.01, 600.0, "s"))
    motor_command_autopilots: tuple[int, ...] = field(default=(0,), metadata=bounds(0, 255))
    gcs_targets: tuple[str, ...] = ("127.0.0.1:14550",)
    gcs_broadcast: str | None = None
    uid: int = field(default=0, metadata=bounds(0, 2**64 - 1))
    gcs_signing: SigningConfig | None = None
    vehicle_signing: SigningConfig | None = None
    gcs_allowed_sysids: tuple[int, ...] = field(default=(255, 245), metadata=IDS)
    gcs_anyone_may_command: bool = False
    vehicle_bind: str = "auto"
    vehicle_peer: str | None = None

    def check(self) -> None:
        """Each GCS target, the broadcast address and the vehicle peer is ``HOST:PORT``
        (port 1..65535); the vehicle bind is ``auto``, ``HOST`` or ``HOST:PORT``; some
        system id may command."""
        named = [("gcs_targets", t) for t in self.gcs_targets]
        if self.gcs_broadcast is not None:
            named.append(("gcs_broadcast", self.gcs_broadcast))
        if self.vehicle_peer is not None:
            named.append(("vehicle_peer", self.vehicle_peer))
        for key, text in named:
            host, sep, port = text.rpartition(":")
            good = bool(sep and host) and port.isdigit() and 0 < int(port) <= 65535
            require(good, key, f"{text!r} is not HOST:PORT (port 1..65535)")
        if self.vehicle_bind != "auto":
            host, sep, port = self.vehicle_bind.rpartition(":")
            good = (bool(host) and port.isdigit() and int(port) <= 65535) if sep else bool(port)
            require(good, "vehicle_bind", f"{self.vehicle_bind!r} is not auto, HOST or HOST:PORT")
        require(
            bool(self.gcs_allowed_sysids) or self.gcs_anyone_may_command,
            "gcs_allowed_sysids",
            "empty: nobody could command (set gcs_anyone_may_command: true to let anyone)",
        )


@dataclass(frozen=True)
class DaemonConfig(Section):
    """The ``offboard run`` loop.

    Attributes:
        clock: ``realtime`` (monotonic 20 Hz) or ``lockstep`` (one tick per emulator state).
        output_mode: ``auto`` (what the vehicle's autopilot adapter takes: ``actuator``
            for the generic vehicle, ``attitude_rate`` for PX4 and ArduPilot), ``actuator``
            (controls normalised 0..1 of each motor's max speed), ``motor_speed`` (controls
            in rad/s) or ``attitude_rate`` (SET_ATTITUDE_TARGET: body rates FRD one period
            ahead and normalised thrust). A mode the vehicle's autopilot does not take: the
            daemon refuses to command it.
        motor_channels: controls[] index of motors 1..4 (four distinct indices 0..7).
        arm_on_start: arm the vehicle once its link is up and the idle command stream has
            run ``session.arm_stream_s`` (SITL convenience: off by default and in the
            service's configuration; an operator, a GCS or a mission start arms instead).
            Once per run: never again after a disarm, a failsafe or a crash.
        log_dir: where the per-run flight logs go.
        stream_rate_hz: ATTITUDE / LOCAL_POSITION_NED rate requested from the vehicle, Hz
            (0.1..1000).
        telemetry_decimation: solver telemetry (DEBUG_VECT) goes out every this many ticks
            (1..100 000).
        tlog: also record every MAVLink datagram of the vehicle link in a ``.tlog``.
        log_max_mb: the runs' logs in ``log_dir`` take at most this much, MB (1..10^6):
            the oldest runs are deleted first, never the current one, which stops being
            written once it alone reaches the bound.
        log_keep: at most this many runs' logs are kept in ``log_dir``, the current one
            included (1..100 000).
        busy_poll_s: before each wait the loop polls its links without sleeping for up to
            this long, s (0..1; 0: it sleeps at once). A sleeping CPU wakes slowly, and the
            latency path pays for it (:mod:`offboard.io.waiting`); polling costs a core while
            it polls. 0.05 covers the gap between lockstep states and between 50 Hz
            real-time ones (the core stays busy).
    """

    clock: Literal["realtime", "lockstep"] = "realtime"
    output_mode: OutputModeSetting = "auto"
    motor_channels: tuple[int, int, int, int] = field(default=(0, 1, 2, 3), metadata=bounds(0, 7))
    arm_on_start: bool = False
    log_dir: str = "/var/log/offboard"
    stream_rate_hz: float = field(default=50.0, metadata=bounds(0.1, 1000.0, "Hz"))
    telemetry_decimation: int = field(default=1, metadata=bounds(1, 100_000, "ticks"))
    tlog: bool = False
    log_max_mb: float = field(default=1024.0, metadata=bounds(1.0, 1e6, "MB"))
    log_keep: int = field(default=100, metadata=bounds(1, 100_000, "runs"))
    busy_poll_s: float = field(default=0.0, metadata=bounds(0.0, 1.0, "s"))

    def check(self) -> None:
        """The motor channels are distinct."""
        require(
            len(set(self.motor_channels)) == len(self.motor_channels),
            "motor_channels",
            "must be four distinct indices in 0..7",
        )


@dataclass(frozen=True)
class AutopilotConfig(Section):
    """What the daemon assumes of a PX4 or ArduPilot vehicle (``attitude_rate`` output).

    Attributes:
        hover_throttle: the normalised thrust that hovers the vehicle, in (0, 1), used when
            the vehicle does not answer for its own (PX4 MPC_THR_HOVER, ArduPilot
            MOT_THST_HOVER; the vehicle's value wins when it answers); null: read it, and
            refuse to arm without it.
    """

    hover_throttle: float | None = field(
        default=None, metadata=bounds(0.0, 1.0, lo_open=True, hi_open=True)
    )


@dataclass(frozen=True)
class SessionConfig(Section):
    """The vehicle session (README, 'The vehicle session'): arming, takeoff, landing, stop.

    Heights are above the ground: the model-frame z where the vehicle was armed on the
    ground, else ``ground_altitude_m``.

    Attributes:
        arm_stream_s: idle commands stream this long before an arm goes to the vehicle, s
            (the vehicle, like PX4 for offboard control, refuses to arm without a stream).
        arm_timeout_s: an arm or disarm the vehicle does not answer in this long fails, s.
        arm_max_tilt_deg: an arm is refused with roll or pitch beyond this, deg.
        takeoff_altitude_m: takeoff height when a request names none, m.
        climb_speed_m_s, climb_accel_m_s2: takeoff ramp limits, m/s and m/s^2.
        descent_speed_m_s: landing ramp speed down to ``land_slow_height_m``, m/s.
        land_speed_m_s: landing speed below ``land_slow_height_m``, m/s.
        land_slow_height_m: height where the landing slows down, m.
        descent_accel_m_s2: landing ramp acceleration limit, m/s^2.
        touchdown_height_m, touchdown_speed_m_s, touchdown_time_s: touchdown is detected
            after the vehicle stayed below this height and this vertical speed for this long
            while landing with the commanded thrust below ``touchdown_thrust_fraction`` of
            hover (m, m/s, s, fraction).
        disarm_landed_s: disarm this long after touchdown (PX4's COM_DISARM_LAND), s.
        disarm_preflight_s: disarm an armed vehicle left on the ground without a takeoff
            after this long (PX4's COM_DISARM_PRFLT), s.
        crash_speed_m_s: a touchdown faster than this is a crash, m/s.
        crash_tilt_deg, crash_height_m: tilt beyond this below this height is a crash.
        stop_action: what the vehicle is asked for when the daemon stops in flight (SIGTERM,
            SIGINT): ``land`` or ``hold`` by itself, or ``handover`` (nothing: its
            command-loss failsafe).
        stop_ack_timeout_s: how long a stop waits for the vehicle's ACK, s ((0, 1.5]: the
            daemon exits within 2 s of the signal).
        restart_in_air: a vehicle found armed in the air when the link comes up (the daemon
            restarted): ``hold`` takes it back and holds where it is; ``leave`` leaves it to
            itself.
        ground_altitude_m: model-frame z of the ground when it was not measured at arming, m.
    """

    arm_stream_s: float = field(default=0.6, metadata=bounds(0.0, 60.0, "s"))
    arm_timeout_s: float = field(default=3.0, metadata=positive(60.0, "s"))
    arm_max_tilt_deg: float = field(
        default=10.0, metadata=bounds(0.0, 90.0, "deg", lo_open=True, hi_open=True)
    )
    takeoff_altitude_m: float = field(default=10.0, metadata=positive(1000.0, "m"))
    climb_speed_m_s: float = field(default=1.5, metadata=positive(20.0, "m/s"))
    climb_accel_m_s2: float = field(default=1.0, metadata=positive(20.0, "m/s^2"))
    descent_speed_m_s: float = field(default=1.0, metadata=positive(20.0, "m/s"))
    land_speed_m_s: float = field(default=0.5, metadata=positive(5.0, "m/s"))
    land_slow_height_m: float = field(default=2.0, metadata=bounds(0.0, 1000.0, "m"))
    descent_accel_m_s2: float = field(default=1.0, metadata=positive(20.0, "m/s^2"))
    touchdown_height_m: float = field(default=0.3, metadata=positive(10.0, "m"))
    touchdown_speed_m_s: float = field(default=0.3, metadata=positive(10.0, "m/s"))
    touchdown_time_s: float = field(default=0.5, metadata=bounds(0.0, 60.0, "s"))
    touchdown_thrust_fraction: float = field(default=0.9, metadata=positive(2.0))
    disarm_landed_s: float = field(default=2.0, metadata=bounds(0.0, 600.0, "s"))
    disarm_preflight_s: float = field(default=10.0, metadata=bounds(0.0, 3600.0, "s"))
    crash_speed_m_s: float = field(default=2.0, metadata=positive(100.0, "m/s"))
    crash_tilt_deg: float = field(
        default=60.0, metadata=bounds(0.0, 180.0, "deg", lo_open=True, hi_open=True)
    )
    crash_height_m: float = field(default=1.0, metadata=positive(100.0, "m"))
    stop_action: Literal["land", "hold", "handover"] = "land"
    stop_ack_timeout_s: float = field(default=1.0, metadata=positive(1.5, "s"))
    restart_in_air: Literal["hold", "leave"] = "hold"
    ground_altitude_m: float = field(default=0.0, metadata=bounds(-1000.0, 20_000.0, "m"))

    def check(self) -> None:
        """Touchdown is below the slow-down height."""
        require(
            self.touchdown_height_m <= max(self.land_slow_height_m, self.touchdown_height_m),
            "touchdown_height_m",
            "above land_slow_height_m",
        )


@dataclass(frozen=True)
class SafetyConfig(Section):
    """Watchdogs and envelope of the daemon (rung 5 of the ladder).

    Attributes:
        stale_state_periods: the state is stale after this many control periods without one
            ((0, 1000]).
        max_tilt_deg: roll or pitch beyond this leaves the envelope, deg ((0, 90)).
        min_altitude_m, max_altitude_m: altitude envelope (model frame z, up), m
            (-1000..20 000 each: below a take-off point to above any multicopter ceiling).
        geofence_radius_m: horizontal distance from the origin allowed, m ((0, 100 km]).
        max_fallback_ticks: consecutive ticks on the LQR fallback (rung 4) before the daemon
            stops commanding and hands over to the vehicle's failsafe (1..1 000 000).
        max_consecutive_overruns: consecutive control ticks that miss their period before the
            daemon hands over (1..1 000 000).
        divergence_enabled: run the MPC's divergence watchdog
            (:mod:`offboard.core.control.divergence`); off by default: a strong torque gust
            trips it too, and the LQR recovers from that worse than the relaxed MPC does.
        divergence_position_m: the MPC drops to its LQR rung when the filtered position
            innovation (measured minus one-step-predicted x, y, z: Euclidean norm) passes this,
            m ((0, 1000]).
        divergence_attitude_deg: the same for roll, pitch, yaw (norm of the innovation), deg
            ((0, 180]).
        divergence_filter_ticks: time constant of the innovation's moving average, control
            periods (1..1000; 1: no filtering).
        divergence_hold_ticks: after a trip the LQR flies at least this many ticks, and until
            both filtered innovations are below half their bounds (1..1 000 000; at or above
            ``max_fallback_ticks`` every trip hands over).
        divergence_max_trips: the daemon hands over at this many divergence trips since the
            latches were last cleared (latched; 1..1000).
    """

    stale_state_periods: float = field(default=3.0, metadata=positive(1000.0, "periods"))
    max_tilt_deg: float = field(
        default=45.0, metadata=bounds(0.0, 90.0, "deg", lo_open=True, hi_open=True)
    )
    min_altitude_m: float = field(default=-1.0, metadata=bounds(-1000.0, 20_000.0, "m"))
    max_altitude_m: float = field(default=120.0, metadata=bounds(-1000.0, 20_000.0, "m"))
    geofence_radius_m: float = field(default=200.0, metadata=positive(MAX_DISTANCE_M, "m"))
    max_fallback_ticks: int = field(default=40, metadata=bounds(1, 1_000_000, "ticks"))
    max_consecutive_overruns: int = field(default=10, metadata=bounds(1, 1_000_000, "ticks"))
    divergence_enabled: bool = False
    divergence_position_m: float = field(default=0.5, metadata=positive(1000.0, "m"))
    divergence_attitude_deg: float = field(default=3.0, metadata=positive(180.0, "deg"))
    divergence_filter_ticks: float = field(default=4.0, metadata=bounds(1.0, 1000.0, "ticks"))
    divergence_hold_ticks: int = field(default=10, metadata=bounds(1, 1_000_000, "ticks"))
    divergence_max_trips: int = field(default=3, metadata=bounds(1, 1000, "trips"))

    def check(self) -> None:
        """The altitude band is not empty."""
        require(self.min_altitude_m < self.max_altitude_m, "min_altitude_m", "min >= max")


@dataclass(frozen=True)
class StepConfig(Section):
    """One timed step of a ``steps`` reference: at ``at_s`` (0..1 day, s) ``output`` jumps
    to ``value`` (m or deg, within +-100 000)."""

    at_s: float = field(metadata=bounds(0.0, MAX_FLIGHT_TIME_S, "s"))
    output: Literal["x", "y", "z", "yaw"]
    value: float = field(metadata=bounds(-MAX_DISTANCE_M, MAX_DISTANCE_M, "m or deg"))


@dataclass(frozen=True)
class ReferenceConfig(Section):
    """The reference the daemon flies until a mission is started.

    Attributes:
        kind: ``hold`` (hold ``position_m``), ``steps`` or ``helix`` (section 5.1).
        position_m: hold position / start of the steps, model frame (x fwd, y left, z up), m
            (+-100 km each).
        yaw_deg: yaw reference, deg (+-360: a turn either way).
        steps: timed steps, each ``{at_s, output, value}`` (value in m or deg).
        helix_radius_m, helix_omega_rad_s, helix_climb_rate_m_s: the helix (section 5.1);
            it starts at ``position_m`` (its centre is ``helix_radius_m`` behind it in x);
            radius 0..10 000 m, angular rate +-10 rad/s, climb rate +-20 m/s.
        helix_start_s: flight time at which the helix starts (held before), s (0..1 day).
        helix_duration_s: after this long the helix holds its last point (None: never), s
            ((0, 1 day]).
    """

    kind: Literal["hold", "steps", "helix"] = "hold"
    position_m: tuple[float, float, float] = field(
        default=(0.0, 0.0, 10.0), metadata=bounds(-MAX_DISTANCE_M, MAX_DISTANCE_M, "m")
    )
    yaw_deg: float = field(default=0.0, metadata=bounds(-360.0, 360.0, "deg"))
    steps: tuple[StepConfig, ...] = ()
    helix_radius_m: float = field(default=2.0, metadata=bounds(0.0, 10_000.0, "m"))
    helix_omega_rad_s: float = field(default=0.2, metadata=bounds(-10.0, 10.0, "rad/s"))
    helix_climb_rate_m_s: float = field(default=0.2, metadata=bounds(-20.0, 20.0, "m/s"))
    helix_start_s: float = field(default=0.0, metadata=bounds(0.0, MAX_FLIGHT_TIME_S, "s"))
    helix_duration_s: float | None = field(default=None, metadata=positive(MAX_FLIGHT_TIME_S, "s"))


@dataclass(frozen=True)
class MissionConfig(Section):
    """The daemon's mission microservice (offboard/mission): transfer, storage and motion.

    The geofence that mission items must respect is ``safety`` (radius and altitude band).
    Speeds are bounded by 50 m/s horizontally and 20 m/s vertically, accelerations by
    20 m/s^2 (2 g), protocol timeouts by 60 s (a ground station gives up long before).

    Attributes:
        max_items: largest mission accepted (MAV_MISSION_NO_SPACE beyond; 1..65535, the
            uint16 sequence numbers).
        storage_path: where the accepted mission is persisted (atomically).
        item_timeout_s: wait for the next item / request before retrying (QGC's 1.5 s), s.
        max_retries: retries of one request before the transfer is cancelled (0..100).
        cruise_speed_m_s: default horizontal speed along waypoint legs, m/s.
        max_speed_m_s: largest horizontal speed DO_CHANGE_SPEED may set, m/s.
        climb_speed_m_s, descent_speed_m_s: default vertical speeds, m/s.
        max_vertical_speed_m_s: largest vertical speed DO_CHANGE_SPEED may set, m/s.
        horizontal_accel_m_s2: peak horizontal acceleration of a leg, m/s^2 (the +-5 degree
            tilt band allows about g tan 5 deg = 0.86 m/s^2).
        vertical_accel_m_s2: peak vertical acceleration of a leg, m/s^2.
        yaw_rate_deg_s: largest yaw rate of a leg, deg/s ((0, 360]).
        acceptance_radius_m: acceptance radius of items that give 0, m ((0, 1000]).
        land_descent_speed_m_s: vertical speed of NAV_LAND, m/s ((0, 10]).
        current_interval_s: period of the MISSION_CURRENT stream, s ([0.01, 60]).
        home_latitude_deg, home_longitude_deg: WGS-84 position of the local origin; when set,
            items in global frames are accepted and mapped to local NED (flat earth about
            home); when None, global frames get MAV_MISSION_UNSUPPORTED_FRAME. Latitude
            within +-89 deg (the flat-earth map breaks down at the poles), longitude +-180.
        home_altitude_m: altitude AMSL of the local origin (for MAV_FRAME_GLOBAL), m
            (-500..10 000: the Dead Sea shore to above any airfield).
    """

    max_items: int = field(default=256, metadata=bounds(1, 65535, "items"))
    storage_path: str = "/var/lib/offboard/mission.json"
    item_timeout_s: float = field(default=1.5, metadata=positive(60.0, "s"))
    max_retries: int = field(default=5, metadata=bounds(0, 100))
    cruise_speed_m_s: float = field(default=2.0, metadata=positive(50.0, "m/s"))
    max_speed_m_s: float = field(default=5.0, metadata=positive(50.0, "m/s"))
    climb_speed_m_s: float = field(default=1.0, metadata=positive(20.0, "m/s"))
    descent_speed_m_s: float = field(default=0.7, metadata=positive(20.0, "m/s"))
    max_vertical_speed_m_s: float = field(default=2.0, metadata=positive(20.0, "m/s"))
    horizontal_accel_m_s2: float = field(default=0.5, metadata=positive(20.0, "m/s^2"))
    vertical_accel_m_s2: float = field(default=0.5, metadata=positive(20.0, "m/s^2"))
    yaw_rate_deg_s: float = field(default=30.0, metadata=positive(360.0, "deg/s"))
    acceptance_radius_m: float = field(default=0.5, metadata=positive(1000.0, "m"))
    land_descent_speed_m_s: float = field(default=0.5, metadata=positive(10.0, "m/s"))
    current_interval_s: float = field(default=1.0, metadata=bounds(0.01, 60.0, "s"))
    home_latitude_deg: float | None = field(default=None, metadata=bounds(-89.0, 89.0, "deg"))
    home_longitude_deg: float | None = field(default=None, metadata=bounds(-180.0, 180.0, "deg"))
    home_altitude_m: float = field(default=0.0, metadata=bounds(-500.0, 10_000.0, "m"))
    resume_on_restart: bool = False

    def check(self) -> None:
        """Home is given whole or not at all; the cruise speed is within the maximum."""
        require(
            (self.home_latitude_deg is None) == (self.home_longitude_deg is None),
            "home_latitude_deg",
            "give both home_latitude_deg and home_longitude_deg, or neither",
        )
        require(self.cruise_speed_m_s <= self.max_speed_m_s, "cruise_speed_m_s", "> max_speed_m_s")


GAINS = bounds(0.0, 1e4)
"""Range of a PID gain (kp 1/s^2, ki 1/s^3, kd 1/s): 0..10 000 (the stiffest default is 100)."""


@dataclass(frozen=True)
class PIDConfig(Section):
    """Gains of the PID attitude and altitude stabiliser (``controller: pid``).

    The law of Castillo et al. (2004): thrust ``m (g + a_z) / (cos phi cos theta)`` with
    ``a_z`` a PID on the altitude error, and a PID per angle giving an angular acceleration
    that is multiplied by the axis inertia. Gains are per unit mass / inertia, so they are
    the coefficients of the closed-loop polynomials: ``kp`` in 1/s^2, ``ki`` in 1/s^3,
    ``kd`` in 1/s. x and y are not controlled.

    Attributes:
        altitude_gains: (kp, ki, kd) on z (each 0..1e4, kp > 0).
        roll_pitch_gains: (kp, ki, kd) on roll and on pitch.
        yaw_gains: (kp, ki, kd) on yaw.
        integral_limit: each integrator state (error x time) is clipped to +- this (m s or
            rad s): anti-windup (6 m s lets ki = 0.3 carry 1.8 m/s^2: a 20 % heavier vehicle);
            0..1000.
        integral_zone_m, integral_zone_deg: an integrator accumulates only while its error
            is inside +- this zone (conditional integration: no windup during a 10 m step);
            (0, 1000] m and (0, 180] deg.
        max_vertical_accel_m_s2: the altitude PID's acceleration demand is clipped to +- this
            ((0, 100] m/s^2, about 10 g).
    """

    altitude_gains: tuple[float, float, float] = field(default=(2.25, 0.3, 3.0), metadata=GAINS)
    roll_pitch_gains: tuple[float, float, float] = field(
        default=(100.0, 20.0, 14.0), metadata=GAINS
    )
    yaw_gains: tuple[float, float, float] = field(default=(4.0, 0.5, 4.0), metadata=GAINS)
    integral_limit: float = field(default=6.0, metadata=bounds(0.0, 1000.0, "m s or rad s"))
    integral_zone_m: float = field(default=1.0, metadata=positive(1000.0, "m"))
    integral_zone_deg: float = field(default=2.0, metadata=positive(180.0, "deg"))
    max_vertical_accel_m_s2: float = field(default=9.0, metadata=positive(100.0, "m/s^2"))

    def check(self) -> None:
        """Every kp is positive."""
        for key in ("altitude_gains", "roll_pitch_gains", "yaw_gains"):
            require(getattr(self, key)[0] > 0, key, "gains must be finite and >= 0, kp > 0")


ALPHAS = positive(1000.0, "1/s")
"""Range of a backstepping gain: (0, 1000] 1/s."""


@dataclass(frozen=True)
class BacksteppingConfig(Section):
    """Gains of the backstepping controller of Bouabdallah and Siegwart (2005).

    Each subsystem (roll, pitch, yaw, z, x, y) is a double integrator closed by two
    backstepping steps with positive gains (alpha_1, alpha_2); the tracking errors then obey
    ``e'' + (a1 + a2) e' + (1 + a1 a2) e = 0`` (units 1/s). x and y produce virtual roll and
    pitch commands for the attitude loops.

    Attributes:
        roll_alphas, pitch_alphas, yaw_alphas, z_alphas, x_alphas, y_alphas: (alpha_1,
            alpha_2) per subsystem, 1/s ((0, 1000] each).
        max_tilt_deg: virtual roll and pitch commands are clipped to +- this, deg ((0, 90)).
        max_vertical_accel_m_s2: the z subsystem's acceleration demand is clipped to +- this
            ((0, 100] m/s^2).
        max_feedforward_speed_m_s, max_feedforward_accel_m_s2: reference derivatives taken
            from the preview are clipped to these (a step would otherwise look infinitely
            fast); 0..100 m/s and 0..100 m/s^2.
    """

    roll_alphas: tuple[float, float] = field(default=(10.0, 10.0), metadata=ALPHAS)
    pitch_alphas: tuple[float, float] = field(default=(10.0, 10.0), metadata=ALPHAS)
    yaw_alphas: tuple[float, float] = field(default=(2.0, 2.0), metadata=ALPHAS)
    z_alphas: tuple[float, float] = field(default=(1.5, 1.5), metadata=ALPHAS)
    x_alphas: tuple[float, float] = field(default=(0.7, 3.0), metadata=ALPHAS)
    y_alphas: tuple[float, float] = field(default=(0.7, 3.0), metadata=ALPHAS)
    max_tilt_deg: float = field(
        default=35.0, metadata=bounds(0.0, 90.0, "deg", lo_open=True, hi_open=True)
    )
    max_vertical_accel_m_s2: float = field(default=12.0, metadata=positive(100.0, "m/s^2"))
    max_feedforward_speed_m_s: float = field(default=3.0, metadata=bounds(0.0, 100.0, "m/s"))
    max_feedforward_accel_m_s2: float = field(default=3.0, metadata=bounds(0.0, 100.0, "m/s^2"))


@dataclass(frozen=True)
class Config(Section):
    """The whole flight configuration; sections default to the flight profile (the MPC's
    tuning: see :class:`MPCConfig`; everything else is the paper's vehicle and loop).

    The emulator's settings are not part of it: they belong to the simulator
    (:mod:`sim.config`), which reads its own file.
    """

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    controller: Literal["mpc", "pid", "backstepping"] = "mpc"
    pid: PIDConfig = field(default_factory=PIDConfig)
    backstepping: BacksteppingConfig = field(default_factory=BacksteppingConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    session: SessionConfig = field(default_factory=SessionConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)

    def replace(self, **sections: Any) -> Config:
        """A copy with whole sections replaced (validated like a loaded file)."""
        return dataclasses.replace(self, **sections)


PAPER_MPC: Mapping[str, Any] = {
    "prediction_horizon": 70,
    "control_horizon": 5,
    "output_weights": (1, 1, 1, 0, 0, 10),
    "rate_weights": (0.0, 0.0),
    "input_weights": (0.01, 0.01, 0.01, 0.01),
    "actuator_delay_s": 0.0,
    "motor_time_constant_s": 0.0,
    "move_steps": (),
    "translation_increment_gain": 1.0,
}
"""The paper's MPC (section 5: N = 70, M = 5 moves one step apart, rho = 0.01, mu = (1, 1, 1,
0, 0, 10), the measured state increment), no delay or rotor-lag compensation: what
``offboard-sim experiment paper`` flies."""

PROFILES: Mapping[str, Mapping[str, Mapping[str, Any]]] = {
    "flight": {},
    "paper": {"mpc": PAPER_MPC},
}
"""Named starting points of a config file (its top-level ``profile`` key, default
``flight``): the values a profile sets, under which the file's own keys apply."""

PROFILE_KEY = "profile"


def config_from_mapping(data: Mapping[str, Any], source: str | None = None) -> Config:
    """Validate a parsed mapping into a :class:`Config`.

    A top-level ``profile`` (``flight`` or ``paper``) picks the values the file starts from;
    the file's own keys override them, section by section.

    Raises:
        ConfigError: naming ``source`` and the dotted key of the first bad value.
    """
    return parse(Config, with_profile(data, source), source)


def with_profile(data: Mapping[str, Any], source: str | None = None) -> Mapping[str, Any]:
    """``data`` with its ``profile`` key replaced by the values that profile sets.

    Raises:
        ConfigError: the profile is not a known name.
    """
    name = data.get(PROFILE_KEY, "flight")
    if not isinstance(name, str) or name not in PROFILES:
        known = ", ".join(PROFILES)
        raise ConfigError(f"unknown profile {name!r} (known: {known})", path=source, key="profile")
    merged: dict[str, Any] = {key: dict(values) for key, values in PROFILES[name].items()}
    for key, value in data.items():
        if key == PROFILE_KEY:
            continue
        base = merged.get(key)
        merged[key] = (
            {**base, **value} if base is not None and isinstance(value, Mapping) else value
        )
    return merged


def profile_config(name: str) -> Config:
    """The configuration of the named profile with nothing else changed.

    Raises:
        ConfigError: ``name`` is not a profile.
    """
    return config_from_mapping({PROFILE_KEY: name}, source=f"profile {name}")


__all__ = [
    "OUTPUT_NAMES",
    "PAPER_MPC",
    "PROFILES",
    "RPM_TO_RAD_S",
    "AutopilotConfig",
    "BacksteppingConfig",
    "Config",
    "DaemonConfig",
    "LinkConfig",
    "MPCConfig",
    "MissionConfig",
    "OutputConstraint",
    "PIDConfig",
    "ReferenceConfig",
    "SafetyConfig",
    "SigningConfig",
    "SolverConfig",
    "StepConfig",
    "VehicleConfig",
    "config_from_mapping",
    "profile_config",
    "with_profile",
]
