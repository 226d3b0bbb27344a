"""The daemon seam: :class:`MissionGcsHandler` implements ``offboard.daemon.seams.GcsHandler``.

Wiring in the daemon is one factory::

    from offboard.daemon.gcs import mission_handler_factory
    gcs_handler = mission_handler_factory(config)(port)   # port: offboard.daemon.seams.DaemonPort

It answers the mission protocol and the mission commands on the GCS link (for compid 191
and, with ``present_as_autopilot``, for the vehicle's compid 1 as ground stations expect;
then MISSION_CURRENT, MISSION_ITEM_REACHED and the answers to requests for compid 0 come from
1 as well, so a GCS sees every mission message from the component it talks to),
forwards ARM/DISARM to the daemon (``port.request_arm``), advances the mission every control
tick and, while a mission flies, returns the reference source the tick must use.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable

import numpy as np

from offboard.config import Config
from offboard.core.mission.executor import MissionState
from offboard.core.mission.persistence import MissionPersistence
from offboard.core.mission.service import ArmRequest, MissionService
from offboard.core.model import FloatArray
from offboard.daemon.mission_endpoint import MissionEndpoint, Request
from offboard.daemon.seams import DaemonPort, GcsHandler, ReferenceSource, TickView
from offboard.io.mission_store import MissionStore
from offboard.mavlink.codec import Encodable
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.enums import (
    MAV_CMD_DO_PAUSE_CONTINUE,
    MAV_CMD_MISSION_START,
    MAV_RESULT_ACCEPTED,
)

_LOG = logging.getLogger(__name__)


def _drop(msg: Encodable, sender: Peer) -> bool:
    """Send nowhere."""
    return False


class MissionReference:
    """A ``ReferenceSource`` over the mission executor (model frame rows)."""

    def __init__(self, service: MissionService) -> None:
        self._service = service

    def preview(self, t_s: float, period_s: float, horizon: int) -> FloatArray:
        """r(t + i Ts), i = 1..N (N x 6)."""
        return self._service.executor.preview(t_s, horizon, period_s)

    def reference_at(self, t_s: float) -> FloatArray:
        """r(t) (6)."""
        row: FloatArray = self._service.executor.sample(np.array([t_s]), t_s)[0]
        return row


class MissionGcsHandler:
    """Missions on the daemon's GCS link (see the module docstring).

    Args:
        port: what the daemon lends (GCS link, flight time, latest state, arming).
        config: the whole config.
        store: where missions are kept (default: the file ``config.mission.storage_path``).
        present_as_autopilot: also answer requests addressed to the vehicle's component.
        clock: monotonic clock, s.
    """

    def __init__(
        self,
        port: DaemonPort,
        config: Config,
        store: MissionPersistence | None = None,
        present_as_autopilot: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._port = port
        if store is None:
            store = MissionStore.for_config(config)
        self.service = MissionService(config, clock(), store)
        ids = [config.link.component_id]
        if present_as_autopilot:
            ids.append(config.link.vehicle_component_id)
        gcs = port.gcs
        # no GCS link: missions restored from disk still fly; nothing to answer
        send = gcs.send if gcs is not None else _drop
        self.endpoint = MissionEndpoint(
            self.service,
            send,
            Peer(config.link.system_id, config.link.component_id),
            ids,
            on_arm=self._arm,
            answer_unknown_commands=True,
            stream_component_id=ids[-1],
        )
        self._reference = MissionReference(self.service)
        if self.service.restore_problem:
            _LOG.error("mission restore: %s", self.service.restore_problem)
            port.status_text(3, "Stored mission unusable")
        elif self.service.mission.count:
            _LOG.info("mission restored: %d items", self.service.mission.count)

    def _arm(self, request: ArmRequest) -> int:
        self._port.request_arm(request.arm)
        return MAV_RESULT_ACCEPTED

    def on_gcs_message(self, msg: Request, now_s: float) -> None:
        """One routed GCS message."""
        self.endpoint.handle_message(msg, now_s, self._port.flight_time_s, self._port.latest_state)
        self.endpoint.poll(now_s)

    def on_tick(self, view: TickView) -> ReferenceSource | None:
        """Advance the mission; its reference while it flies."""
        self.endpoint.tick(view.t_s, view.state)
        self.endpoint.poll(view.now_s)
        if self.service.landed_pending:
            self.service.landed_pending = False
            self._port.mission_landed()
        return self._reference if self.service.flying else None

    def mission_count(self) -> int:
        """Items of the mission loaded."""
        return self.service.mission.count

    def mission_active(self) -> bool:
        """Whether the mission is being flown."""
        return self.service.executor.state == MissionState.ACTIVE

    def start_mission(self, now_s: float, t_s: float, state: FloatArray, resume: bool) -> bool:
        """Start (or, after a restart, resume) the mission from ``state``."""
        if resume:
            started = self.service.resume_after_restart(t_s, state)
        else:
            outcome = self.service.command(
                MAV_CMD_MISSION_START, (math.nan,), t_s, state, Peer(0, 0)
            )
            started = outcome is not None and outcome.result == MAV_RESULT_ACCEPTED
            if outcome is not None:
                for out in outcome.outgoing:
                    self.endpoint.send_outgoing(out)
        self.endpoint.poll(now_s)
        return started and self.service.flying

    def pause_mission(self, now_s: float, t_s: float) -> None:
        """Pause the mission (DO_PAUSE_CONTINUE 0)."""
        self.service.command(MAV_CMD_DO_PAUSE_CONTINUE, (0.0,), t_s, None, Peer(0, 0))
        self.endpoint.poll(now_s)

    def progress(self, t_s: float, state: FloatArray) -> tuple[float, float] | None:
        """Distance and time to the current item."""
        return self.service.progress(t_s, state)

    def on_idle(self, now_s: float) -> None:
        """Timeouts, retries, MISSION_CURRENT."""
        self.endpoint.poll(now_s)


def mission_handler_factory(
    config: Config, store: MissionPersistence | None = None
) -> Callable[[DaemonPort], GcsHandler]:
    """A ``GcsHandlerFactory`` for the daemon (``store`` as :class:`MissionGcsHandler`'s)."""

    def build(port: DaemonPort) -> GcsHandler:
        return MissionGcsHandler(port, config, store)

    return build
