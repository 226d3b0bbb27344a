"""The vehicle session's transition table (README, 'The vehicle session').

Every change of state of :class:`~offboard.core.session.machine.VehicleSession` goes through
:data:`TRANSITIONS`; the README's table is this set, and each entry has a test.
"""

from __future__ import annotations

from offboard.core.session.modes import SessionState

S = SessionState

TRANSITIONS: frozenset[tuple[SessionState, SessionState]] = frozenset(
    {
        (S.DISCONNECTED, S.STANDBY),
        (S.STANDBY, S.ARMING),
        (S.STANDBY, S.LANDED),
        (S.STANDBY, S.HOLD),
        (S.STANDBY, S.VEHICLE_FAILSAFE),
        (S.ARMING, S.STANDBY),
        (S.ARMING, S.LANDED),
        (S.ARMING, S.HOLD),
        (S.ARMING, S.REFERENCE),
        (S.LANDED, S.TAKEOFF),
        (S.LANDED, S.STANDBY),
        (S.TAKEOFF, S.HOLD),
        (S.TAKEOFF, S.REFERENCE),
        (S.TAKEOFF, S.LANDING),
        (S.TAKEOFF, S.MISSION),
        (S.LANDING, S.MISSION),
        (S.HOLD, S.MISSION),
        (S.HOLD, S.LANDING),
        (S.MISSION, S.HOLD),
        (S.MISSION, S.LANDING),
        (S.REFERENCE, S.HOLD),
        (S.REFERENCE, S.MISSION),
        (S.REFERENCE, S.LANDING),
        (S.LANDING, S.HOLD),
        (S.LANDING, S.LANDED),
        (S.HANDOVER, S.TAKEOFF),
        (S.HANDOVER, S.HOLD),
        (S.HANDOVER, S.MISSION),
        (S.HANDOVER, S.REFERENCE),
        (S.HANDOVER, S.LANDING),
        (S.HANDOVER, S.STANDBY),
        (S.HANDOVER, S.VEHICLE_FAILSAFE),
        (S.VEHICLE_FAILSAFE, S.HOLD),
        (S.VEHICLE_FAILSAFE, S.STANDBY),
        (S.CRASHED, S.STANDBY),
    }
    # from every flying state: the daemon's watchdogs hand over, the vehicle fails safe or
    # disarms; from every state but DISCONNECTED: a crash is seen, the link is lost
    | {
        (a, b)
        for a in (S.TAKEOFF, S.HOLD, S.MISSION, S.REFERENCE, S.LANDING)
        for b in (
            S.HANDOVER,
            S.VEHICLE_FAILSAFE,
            S.STANDBY,
        )
    }
    | {(a, S.CRASHED) for a in S if a not in (S.DISCONNECTED, S.CRASHED)}
    | {(a, S.DISCONNECTED) for a in S if a is not S.DISCONNECTED}
)
"""Every allowed (from, to) change of state."""

COMMANDING = frozenset({S.TAKEOFF, S.HOLD, S.MISSION, S.REFERENCE, S.LANDING})
"""States in which the controller flies the vehicle."""

__all__ = ["COMMANDING", "TRANSITIONS"]
