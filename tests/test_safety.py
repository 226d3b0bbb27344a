"""The watchdogs of rung 5, driven directly with injected time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offboard.config import SafetyConfig
from offboard.core.control.base import ControlStatus
from offboard.core.model import N_STATES, PHI, THETA, FloatArray, X, Y, Z
from offboard.core.safety import Fault, SafetyMonitor, Severity, Verdict

TS = 0.05


def hover_state() -> FloatArray:
    xi = np.zeros(N_STATES)
    xi[Z] = 10.0
    return xi


def monitor(**overrides: float) -> SafetyMonitor:
    return SafetyMonitor(SafetyConfig(**overrides), TS, heartbeat_timeout_s=3.0)  # type: ignore[arg-type]


def flying(m: SafetyMonitor, now: float = 0.0) -> None:
    a = m.assess(now, hover_state(), now, now)
    assert a.verdict is Verdict.COMMAND


def test_waits_until_the_vehicle_is_seen() -> None:
    m = monitor()
    a = m.assess(0.0, None, None, None)
    assert a.verdict is Verdict.WAITING
    assert a.events == ()
    a = m.assess(0.5, None, None, 0.4)
    assert a.verdict is Verdict.WAITING


def test_fresh_state_commands_and_the_transition_is_reported() -> None:
    m = monitor()
    a = m.assess(1.0, hover_state(), 0.99, 0.5)
    assert a.verdict is Verdict.COMMAND
    assert a.faults == ()
    assert len(a.events) == 1
    assert a.events[0].previous == "waiting"
    assert a.events[0].current == "command"
    assert m.counters["verdict_command"] == 1


def test_stale_after_three_periods_and_resume() -> None:
    m = monitor()
    flying(m, 0.0)
    assert m.assess(0.149, hover_state(), 0.0, 0.0).verdict is Verdict.COMMAND
    a = m.assess(0.151, hover_state(), 0.0, 0.0)
    assert a.verdict is Verdict.HANDOVER
    assert a.faults == (Fault.STALE_STATE,)
    assert a.events[0].severity is Severity.CRITICAL
    assert "stale_state" in a.events[0].text
    # Still stale: no new event, still counted once.
    assert m.assess(0.3, hover_state(), 0.0, 0.0).events == ()
    assert m.counters["fault_stale_state"] == 1
    a = m.assess(0.4, hover_state(), 0.39, 0.39)
    assert a.verdict is Verdict.COMMAND
    assert a.events[0].current == "command"


def test_state_lost_entirely_is_stale() -> None:
    m = monitor()
    flying(m)
    a = m.assess(0.2, None, None, 0.0)
    assert a.verdict is Verdict.HANDOVER
    assert Fault.STALE_STATE in a.faults


@pytest.mark.parametrize("index", [X, Y, Z, PHI])
def test_non_finite_state_hands_over(index: int) -> None:
    m = monitor()
    flying(m)
    xi = hover_state()
    xi[index] = math.nan
    a = m.assess(0.05, xi, 0.05, 0.05)
    assert a.verdict is Verdict.HANDOVER
    assert a.faults == (Fault.NON_FINITE_STATE,)


@pytest.mark.parametrize(
    ("index", "value", "fault"),
    [
        (PHI, math.radians(46.0), Fault.TILT),
        (THETA, -math.radians(46.0), Fault.TILT),
        (Z, 121.0, Fault.ALTITUDE),
        (Z, -1.5, Fault.ALTITUDE),
        (X, 150.0, Fault.GEOFENCE),
    ],
)
def test_envelope(index: int, value: float, fault: Fault) -> None:
    m = monitor()
    flying(m)
    xi = hover_state()
    xi[index] = value
    if fault is Fault.GEOFENCE:
        xi[Y] = 150.0  # 212 m from the origin, outside the 200 m fence
    a = m.assess(0.05, xi, 0.05, 0.05)
    assert a.verdict is Verdict.HANDOVER
    assert fault in a.faults


def test_inside_envelope_is_fine() -> None:
    m = monitor()
    xi = hover_state()
    xi[PHI] = math.radians(44.0)
    xi[X], xi[Y] = 140.0, 140.0  # 198 m
    assert m.assess(0.0, xi, 0.0, 0.0).verdict is Verdict.COMMAND


def test_heartbeat_loss() -> None:
    m = monitor()
    flying(m)
    assert m.assess(2.9, hover_state(), 2.9, 0.0).verdict is Verdict.COMMAND
    a = m.assess(3.1, hover_state(), 3.1, 0.0)
    assert a.verdict is Verdict.HANDOVER
    assert a.faults == (Fault.HEARTBEAT_LOST,)
    assert m.assess(3.2, hover_state(), 3.2, 3.15).verdict is Verdict.COMMAND


def test_rung_transitions_are_events_and_counted() -> None:
    m = monitor()
    flying(m)
    assert m.record_control(0.0, ControlStatus.OPTIMAL, overran=False) == ()
    ev = m.record_control(0.05, ControlStatus.RELAXED, overran=False, reason="hard QP infeasible")
    assert len(ev) == 1
    assert (ev[0].kind, ev[0].previous, ev[0].current) == ("rung", "optimal", "relaxed")
    assert ev[0].severity is Severity.WARNING
    assert m.record_control(0.10, ControlStatus.RELAXED, overran=False) == ()
    ev = m.record_control(0.15, ControlStatus.OPTIMAL, overran=False)
    assert ev[0].current == "optimal"
    assert m.counters["ticks_relaxed"] == 2
    assert m.counters["rung_relaxed"] == 1
    assert m.counters["ticks_optimal"] == 2


def test_persistent_fallback_latches_a_handover() -> None:
    m = monitor(max_fallback_ticks=3)
    flying(m)
    m.record_control(0.0, ControlStatus.FALLBACK, overran=False)
    m.record_control(0.05, ControlStatus.FALLBACK, overran=False)
    assert m.assess(0.1, hover_state(), 0.1, 0.1).verdict is Verdict.COMMAND
    ev = m.record_control(0.1, ControlStatus.FALLBACK, overran=False)
    assert any(e.kind == "latch" and e.current == "controller_fallback" for e in ev)
    a = m.assess(0.15, hover_state(), 0.15, 0.15)
    assert a.verdict is Verdict.HANDOVER
    assert Fault.CONTROLLER_FALLBACK in a.faults
    # Latched: a good state does not bring it back ...
    assert m.assess(0.2, hover_state(), 0.2, 0.2).verdict is Verdict.HANDOVER
    # ... until cleared on purpose.
    assert m.clear_latched(0.25)
    assert m.assess(0.3, hover_state(), 0.3, 0.3).verdict is Verdict.COMMAND


def test_fallback_streak_resets_on_a_good_tick() -> None:
    m = monitor(max_fallback_ticks=3)
    for k in range(10):
        status = ControlStatus.FALLBACK if k % 2 else ControlStatus.SHIFTED
        m.record_control(k * TS, status, overran=False)
    assert m.latched == frozenset()


def test_consecutive_overruns_latch() -> None:
    m = monitor(max_consecutive_overruns=2)
    flying(m)
    m.record_control(0.0, ControlStatus.OPTIMAL, overran=True)
    m.record_control(0.05, ControlStatus.OPTIMAL, overran=False)
    m.record_control(0.10, ControlStatus.OPTIMAL, overran=True)
    assert m.latched == frozenset()
    m.record_control(0.15, ControlStatus.OPTIMAL, overran=True)
    assert m.latched == frozenset({Fault.OVERRUNS})
    assert m.counters["overruns"] == 3
    assert m.assess(0.2, hover_state(), 0.2, 0.2).verdict is Verdict.HANDOVER


def test_controller_error_latches() -> None:
    m = monitor()
    flying(m)
    ev = m.record_controller_error(0.05, "preview must be finite")
    assert ev[0].reason == "preview must be finite"
    assert m.assess(0.1, hover_state(), 0.1, 0.1).verdict is Verdict.HANDOVER
    assert m.counters["controller_errors"] == 1


def test_event_text_fits_statustext() -> None:
    m = monitor()
    flying(m)
    ev = m.record_control(0.0, ControlStatus.FALLBACK, overran=False, reason="x" * 200)
    assert len(ev[0].text) <= 50


def test_standby_is_waiting_and_reported() -> None:
    m = monitor()
    flying(m)
    a = m.standby(1.0, "vehicle disarmed")
    assert a.verdict is Verdict.WAITING
    assert a.events[0].reason == "vehicle disarmed"
    assert a.events[0].previous == "command"
    assert m.standby(1.1, "vehicle disarmed").events == ()
    assert m.assess(1.2, hover_state(), 1.2, 1.2).verdict is Verdict.COMMAND
