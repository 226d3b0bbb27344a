"""Missions (pure): the MAVLink mission microservice, mission items, trajectories and execution.

The pure part lives here (its typed messages are ``offboard.mavlink.messages.mission``,
decoded and encoded by ``offboard.mavlink.codec``); its shells are elsewhere:

* ``items``      MISSION_ITEM_INT fields (:class:`RawItem`) and typed items, decode + checks.
* ``validate``   whole-mission checks (count, sequence, geofence) -> :class:`Mission` + id.
* ``trajectory`` smooth rest-to-rest legs, holds, the analytic helix; a ``Plan`` Reference.
* ``executor``   current item, MISSION_ITEM_REACHED, pause/resume/land, the N-step preview.
* ``protocol``   the transfer state machine (upload/download/clear, timeouts and retries).
* ``persistence`` :class:`MissionPersistence`, the store the service is given (injected),
  and :class:`MemoryMissionStore`.
* ``service``    :class:`MissionService`: protocol + store + executor + mission commands.

Shells: ``offboard.io.mission_store`` (the daemon's ``MissionPersistence``: a JSON file written
atomically: tmp, fsync, rename, fsync dir),
``offboard.daemon.mission_endpoint`` (typed requests <-> service, :class:`MissionEndpoint`, and
:class:`MissionServer`, an endpoint on its own UDP socket in a thread),
``offboard.daemon.gcs`` (:class:`MissionGcsHandler`, the daemon's ``seams.GcsHandler``), and
the ground side ``offboard.mission`` (``offboard mission ...``).

The seam for the daemon (``offboard.daemon.seams``): ``offboard.daemon.run`` builds
``offboard.daemon.gcs.MissionGcsHandler(port, config)`` (``mission_handler_factory(config)``
is the same as a ``GcsHandlerFactory``) and then calls

* ``on_gcs_message(msg, now_s)`` for every routed GCS message (``now_s`` monotonic),
* ``on_tick(view) -> ReferenceSource | None`` every control tick (``view.t_s`` flight time,
  ``view.state`` the model-frame state); a non-None source is the mission's reference,
  ``preview(t_s, period_s, N) -> N x 6`` in the model frame (NWU),
* ``on_idle(now_s)`` at least once a second (timeouts, retries, MISSION_CURRENT at 1 Hz).

Underneath, :class:`~offboard.core.mission.service.MissionService` is usable directly:
``handle(message, now_s)``, ``poll(now_s)``, ``update(t_s, state)`` and
``command(command_id, params, t_s, state, requester) -> CommandOutcome | None`` return the
typed messages to send; ``preview(t_s, horizon, period_s)`` is the reference while
``flying``. COMPONENT_ARM_DISARM comes back as an ``ArmRequest`` action for the daemon
(the handler calls ``port.request_arm``).

On the GCS link the handler answers the mission protocol and the mission commands for the
daemon's compid 191 and for the vehicle's compid 1 (the daemon relays the vehicle's autopilot
HEARTBEAT, so QGC / MAVSDK address compid 1); other commands addressed there get
MAV_RESULT_UNSUPPORTED. Mission commands: MISSION_START, DO_PAUSE_CONTINUE, NAV_LAND,
DO_SET_MISSION_CURRENT, COMPONENT_ARM_DISARM, and DO_SET_MODE with PX4's AUTO.MISSION /
AUTO.LOITER / AUTO.LAND (what MAVSDK sends to start / pause / land).

Helix item, MAV_CMD_USER_1 (31010), local NED frame: param1 radius m, param2 angular rate
rad/s (> 0 counter-clockwise seen from above), param3 climb rate m/s (up), param4 duration s,
x/y centre north/east (m * 1e4), z altitude of the first turn (NED down, m). See ``items``.
"""
