"""The seams of the daemon loop: where references and ground-station requests plug in.

* A :class:`ReferenceSource` gives the output reference at a flight time and its N-step
  preview. The daemon flies the YAML reference (:class:`StaticReference`) unless the GCS
  handler returns another one for the tick (an active mission).
* A :class:`GcsHandler` receives the GCS-link requests that are not session requests
  (:mod:`offboard.core.session.commands`: those go to the session) and is told about every
  control tick; the session asks it to start, pause or resume the mission. It acts on the
  daemon only through the :class:`DaemonPort` it is built with. The missions package provides
  one; the daemon's own :class:`BasicGcsHandler` refuses what it is handed.

Flight time ``t_s`` is the session clock: seconds of the vehicle's clock since its first state,
and it keeps running across a vehicle restart.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from offboard.config import ReferenceConfig
from offboard.core.model import FloatArray
from offboard.core.reference import Helix, Hold, Reference, Step, Steps, preview
from offboard.mavlink.messages import CommandInt, CommandLong
from offboard.mavlink.messages.enums import MAV_RESULT_UNSUPPORTED

if TYPE_CHECKING:
    from offboard.daemon.links import GcsRequest

_STEP_OUTPUT_INDEX = {"x": 0, "y": 1, "z": 2, "yaw": 5}


class ReferenceSource(Protocol):
    """What the control tick asks for its reference."""

    def preview(self, t_s: float, period_s: float, horizon: int) -> FloatArray:
        """r(t + i Ts), i = 1..N, as an N x 6 array (model frame: m, rad)."""
        ...

    def reference_at(self, t_s: float) -> FloatArray:
        """r(t), the 6-vector y_ref = [x, y, z, phi, theta, psi] (m, rad)."""
        ...


@dataclass(frozen=True)
class StaticReference:
    """A :class:`ReferenceSource` over a pure time function of :mod:`offboard.core.reference`."""

    reference: Reference

    def preview(self, t_s: float, period_s: float, horizon: int) -> FloatArray:
        """The N-step preview."""
        return preview(self.reference, t_s, period_s, horizon)

    def reference_at(self, t_s: float) -> FloatArray:
        """The reference now."""
        row: FloatArray = self.reference.sample(np.array([t_s]))[0]
        return row


@dataclass(frozen=True)
class ShiftedReference:
    """``source`` started at session-clock time ``start_s``: its t = 0 is ``start_s``."""

    source: ReferenceSource
    start_s: float

    def preview(self, t_s: float, period_s: float, horizon: int) -> FloatArray:
        """The N-step preview of ``source`` at ``t_s - start_s``."""
        return self.source.preview(t_s - self.start_s, period_s, horizon)

    def reference_at(self, t_s: float) -> FloatArray:
        """``source`` at ``t_s - start_s``."""
        return self.source.reference_at(t_s - self.start_s)


def reference_from_config(config: ReferenceConfig) -> Reference:
    """The ``reference:`` section as a time function: hold, timed steps or the helix.

    The helix starts at ``position_m`` (its centre is ``helix_radius_m`` behind in x).
    """
    yaw_rad = float(np.radians(config.yaw_deg))
    if config.kind == "steps":
        steps = tuple(
            Step(
                at_s=s.at_s,
                output=_STEP_OUTPUT_INDEX[s.output],
                value=float(np.radians(s.value)) if s.output == "yaw" else s.value,
            )
            for s in config.steps
        )
        return Steps(start_m=config.position_m, steps=steps, start_yaw_rad=yaw_rad)
    if config.kind == "helix":
        x, y, z = config.position_m
        return Helix(
            radius_m=config.helix_radius_m,
            omega_rad_s=config.helix_omega_rad_s,
            climb_rate_m_s=config.helix_climb_rate_m_s,
            centre_m=(x - config.helix_radius_m, y, z),
            start_s=config.helix_start_s,
            duration_s=config.helix_duration_s
            if config.helix_duration_s is not None
            else float("inf"),
            yaw_rad=yaw_rad,
        )
    return Hold(position_m=config.position_m, yaw_rad=yaw_rad)


@dataclass(frozen=True)
class TickView:
    """What a GCS handler learns about each control tick.

    Attributes:
        t_s: flight time, s.
        now_s: monotonic time, s.
        state: model-frame state (do not modify).
        commanding: the daemon sent a command this tick.
        armed: the vehicle is armed.
    """

    t_s: float
    now_s: float
    state: FloatArray
    commanding: bool
    armed: bool


class DaemonPort(Protocol):
    """What a GCS handler may ask of the daemon."""

    @property
    def gcs(self) -> Any:
        """The :class:`~offboard.daemon.links.GcsLink` to answer on (``send`` typed values)."""
        ...

    @property
    def flight_time_s(self) -> float | None:
        """Current flight time, s (None before the first commanded tick)."""
        ...

    @property
    def latest_state(self) -> FloatArray | None:
        """The latest complete model-frame state, or None."""
        ...

    def request_arm(self, arm: bool) -> None:
        """Arm (True) or disarm (False) the vehicle as an operator request (no answer)."""
        ...

    def mission_landed(self) -> None:
        """The mission's land item touched down: the session finishes the landing."""
        ...

    def status_text(self, severity: int, text: str) -> None:
        """Send a STATUSTEXT to ground stations and the log."""
        ...


class GcsHandler(Protocol):
    """Handles GCS requests and may take over the reference."""

    def on_gcs_message(self, msg: GcsRequest, now_s: float) -> None:
        """One routed GCS request (decoded from :data:`offboard.daemon.links.GCS_ROUTED_TYPES`)."""
        ...

    def on_tick(self, view: TickView) -> ReferenceSource | None:
        """Called every control tick before the controller; a source replaces the YAML one."""
        ...

    def on_idle(self, now_s: float) -> None:
        """Called at least once a second (protocol timeouts and retries), monotonic s."""
        ...

    def mission_count(self) -> int:
        """Items of the mission loaded (0: none)."""
        ...

    def mission_active(self) -> bool:
        """Whether the mission is being flown (MISSION_STATE_ACTIVE)."""
        ...

    def start_mission(self, now_s: float, t_s: float, state: FloatArray, resume: bool) -> bool:
        """Start the loaded mission from ``state`` (``resume``: the item it was on before a
        restart, if it was flying); True if it flies now."""
        ...

    def pause_mission(self, now_s: float, t_s: float) -> None:
        """Pause the mission (the session holds by itself)."""
        ...

    def progress(self, t_s: float, state: FloatArray) -> tuple[float, float] | None:
        """Distance to the current item (m) and the time to reach it (s), while one flies."""
        ...


GcsHandlerFactory = Callable[[DaemonPort], GcsHandler]


class BasicGcsHandler:
    """The daemon's own handler, without missions: refuses what the session does not take.

    Mission messages get no answer (a GCS then times out); a COMMAND_LONG that is not a
    session request (those never reach a handler) gets MAV_RESULT_UNSUPPORTED.
    """

    def __init__(self, port: DaemonPort):
        self.port = port

    def on_gcs_message(self, msg: GcsRequest, now_s: float) -> None:
        """Answer COMMAND_LONG."""
        if isinstance(msg, CommandLong | CommandInt):
            self.port.gcs.send_command_ack(msg.command, MAV_RESULT_UNSUPPORTED, msg.source)

    def mission_count(self) -> int:
        """No missions here."""
        return 0

    def mission_active(self) -> bool:
        """No missions here."""
        return False

    def start_mission(self, now_s: float, t_s: float, state: FloatArray, resume: bool) -> bool:
        """No missions here."""
        return False

    def pause_mission(self, now_s: float, t_s: float) -> None:
        """No missions here."""

    def progress(self, t_s: float, state: FloatArray) -> tuple[float, float] | None:
        """No missions here."""
        return None

    def on_tick(self, view: TickView) -> ReferenceSource | None:
        """Never replaces the YAML reference."""
        return None

    def on_idle(self, now_s: float) -> None:
        """Nothing to time out."""


__all__ = [
    "BasicGcsHandler",
    "DaemonPort",
    "GcsHandler",
    "GcsHandlerFactory",
    "ReferenceSource",
    "ShiftedReference",
    "StaticReference",
    "TickView",
    "reference_from_config",
]
