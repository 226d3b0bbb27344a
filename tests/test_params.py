"""The parameter table, PARAM_SET validation, the store and the service behind a fake daemon."""

from __future__ import annotations

import dataclasses
import json
import math
import struct
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.config.declare import field_bounds
from offboard.config.schema import MPCConfig, SessionConfig
from offboard.core.control.flight import FlightController, make_flight_controller
from offboard.core.params.table import PARAM_NAME_CHARS, PARAMS, Apply, index_of
from offboard.core.params.validate import Accepted, Refused, check_set, overlay, value_of
from offboard.core.safety import SafetyMonitor
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState
from offboard.daemon.params import (
    SLOT_S,
    VALUES_PER_SLOT,
    ParamService,
    ParamSetup,
    restore_parameters,
)
from offboard.daemon.run import build_checked_controller
from offboard.io.param_store import ParamStore
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.param import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)

REAL32 = MAV_PARAM_TYPE_REAL32
GCS = Peer(255, 190)


# ---------------------------------------------------------------------- the table
def test_names_are_unique_mavlink_names_and_map_to_bounded_schema_keys() -> None:
    assert len({s.name for s in PARAMS}) == len(PARAMS)
    config = Config()
    for spec in PARAMS:
        assert len(spec.name) <= PARAM_NAME_CHARS
        assert spec.name.isupper()
        section = getattr(config, spec.section)
        assert spec.bounds is field_bounds(type(section), spec.field)  # reused, not restated
        assert math.isfinite(value_of(config, spec))
    assert index_of("MPC_N") == 0


def test_only_parameters_safe_in_flight_are_marked_so() -> None:
    in_flight = {s.name for s in PARAMS if s.in_flight}
    assert "SES_TKOFF_ALT" in in_flight
    assert not in_flight & {"MPC_N", "MPC_RHO", "SAF_MAX_ALT", "LNK_HB_TIMEOUT"}
    assert all(s.apply is Apply.CONTROLLER for s in PARAMS if s.section == "mpc")


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("name", "value", "param_type", "in_flight", "reason"),
    [
        ("NO_SUCH", 1.0, REAL32, False, "no such parameter"),
        ("MPC_N", 50.0, MAV_PARAM_TYPE_INT32, False, "expected REAL32"),
        ("SES_TKOFF_ALT", math.nan, REAL32, False, "nan refused"),
        ("SES_TKOFF_ALT", math.inf, REAL32, False, "inf refused"),
        ("MPC_N", 50.5, REAL32, False, "not whole"),
        ("MPC_N", 5000.0, REAL32, False, "not in [1, 1000] steps"),
        ("SES_TKOFF_ALT", 0.0, REAL32, False, "not in (0, 1000] m"),
        ("MPC_M", 100.0, REAL32, False, "M = 100 > N = 90"),
        ("SAF_MIN_ALT", 500.0, REAL32, False, "min >= max"),
        ("MPC_N", 50.0, REAL32, True, "not while flying"),
        ("SAF_MAX_ALT", 50.0, REAL32, True, "not while flying"),
    ],
)
def test_a_bad_set_is_refused_with_a_short_reason(
    name: str, value: float, param_type: int, in_flight: bool, reason: str
) -> None:
    outcome = check_set(Config(), name, value, param_type, in_flight)
    assert isinstance(outcome, Refused)
    assert reason in outcome.reason
    assert len(outcome.reason) <= 50


def test_every_closed_bound_can_be_set_from_the_wire() -> None:
    # a bound such as 0.01 s arrives as the float32 0.00999999977: it is taken as the bound
    for spec in PARAMS:
        b = spec.bounds
        for bound, is_open in ((b.lo, b.lo_open), (b.hi, b.hi_open)):
            if is_open or (spec.integer and not float(bound).is_integer()):
                continue
            wire = struct.unpack("<f", struct.pack("<f", bound))[0]
            outcome = check_set(Config(), spec.name, wire, REAL32, False)
            if isinstance(outcome, Refused):
                assert "not in" not in outcome.reason, outcome.reason  # (a section rule may say no)
            else:
                assert outcome.value == bound
    just_below = struct.unpack("<f", struct.pack("<f", 0.0099))[0]
    outcome = check_set(Config(), "LNK_HB_TIMEOUT", just_below, REAL32, False)
    assert isinstance(outcome, Refused)


def test_a_good_set_gives_a_validated_config() -> None:
    config = Config()
    outcome = check_set(config, "SES_TKOFF_ALT", 12.5, REAL32, in_flight=True)
    assert isinstance(outcome, Accepted)
    assert outcome.config.session.takeoff_altitude_m == 12.5
    assert config.session.takeoff_altitude_m == 10.0  # the old one untouched
    rho = check_set(config, "MPC_RHO", 500.0, REAL32, in_flight=False)
    assert isinstance(rho, Accepted)
    assert rho.config.mpc.input_weights == (500.0,) * 4
    mu = check_set(config, "MPC_MU_Z", 100.0, REAL32, in_flight=False)
    assert isinstance(mu, Accepted)
    mu_x, mu_y, _, mu_roll, mu_pitch, mu_yaw = config.mpc.output_weights
    assert mu.config.mpc.output_weights == (mu_x, mu_y, 100.0, mu_roll, mu_pitch, mu_yaw)
    n = check_set(config, "MPC_N", 60.0, REAL32, in_flight=False)
    assert isinstance(n, Accepted)
    assert n.config.mpc.prediction_horizon == 60
    assert isinstance(n.config.mpc.prediction_horizon, int)


def test_stored_values_overlay_in_any_order_and_bad_ones_are_skipped() -> None:
    # M = 150 needs N = 200 first: stored in the other order it is retried after N
    got = overlay(Config(), {"MPC_M": 150, "MPC_N": 200, "SES_TKOFF_ALT": 1e9, "X": 1, "Y": "a"})
    assert got.config.mpc.control_horizon == 150
    assert got.config.mpc.prediction_horizon == 200
    assert got.applied == {"MPC_M": 150.0, "MPC_N": 200.0}
    assert len(got.problems) == 3
    assert got.config.session.takeoff_altitude_m == 10.0


# ---------------------------------------------------------------------- the store
def test_store_round_trips_and_a_corrupt_file_is_reported_not_fatal(tmp_path: Path) -> None:
    config = Config().replace(
        mission=dataclasses.replace(
            Config().mission, storage_path=str(tmp_path / "state" / "mission.json")
        )
    )
    store = ParamStore.for_config(config)
    assert store.path == tmp_path / "state" / "params.json"
    assert store.load().values == {}
    store.save({"SES_TKOFF_ALT": 12.5})
    assert store.load().values == {"SES_TKOFF_ALT": 12.5}
    assert not list((tmp_path / "state").glob(".*.tmp"))
    restored, setup = restore_parameters(config, store, None)
    assert restored.session.takeoff_altitude_m == 12.5
    assert setup.problems == ()
    for corrupt in ("{not json", json.dumps({"version": 7, "params": {}}), "[]"):
        store.path.write_text(corrupt, encoding="utf-8")
        restored, setup = restore_parameters(config, store, None)
        assert restored == config
        assert len(setup.problems) == 1
        assert "unusable parameter file" in setup.problems[0]


# ---------------------------------------------------------------------- the service
class FakeGcs:
    def __init__(self) -> None:
        self.sent: list[tuple[Any, Peer | None]] = []

    def send(self, value: Any, sender: Peer | None = None) -> bool:
        self.sent.append((value, sender))
        return True

    def values(self) -> list[ParamValue]:
        return [v for v, _ in self.sent if isinstance(v, ParamValue)]


class FakeDaemon:
    """The attributes a ParamService uses (the real session and safety monitor)."""

    def __init__(self, config: Config, controller: FlightController) -> None:
        self.config = config
        self.controller = controller
        self.session = VehicleSession(config.session, config.link.heartbeat_timeout_s)
        self.safety = SafetyMonitor(config.safety, config.mpc.period_s, 5.0)
        self.commanding = False
        self.gcs = FakeGcs()
        self.texts: list[str] = []

    def status_text(self, severity: int, text: str) -> None:
        self.texts.append(text)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _service(
    tmp_path: Path, build: Any = None, stored: dict[str, float] | None = None
) -> tuple[ParamService, FakeDaemon, Clock]:
    config = Config()
    host = FakeDaemon(config, make_flight_controller(config, time.perf_counter))
    clock = Clock()
    setup = ParamSetup(ParamStore(tmp_path / "params.json"), stored or {}, (), build)
    return ParamService(host, setup, clock), host, clock


def _set(name: str, value: float, compid: int = 1, param_type: int = REAL32) -> ParamSet:
    return ParamSet(GCS, Peer(1, compid), name, value, param_type)


def test_a_list_is_paced_with_index_and_count_from_the_addressed_component(
    tmp_path: Path,
) -> None:
    service, host, clock = _service(tmp_path)
    service.on_message(ParamRequestList(GCS, Peer(1, 191)), clock.now)
    sent_per_poll = []
    while service.deadline_s < math.inf:
        clock.now = max(clock.now, service.deadline_s)
        before = len(host.gcs.values())
        service.poll(clock.now)
        sent_per_poll.append(len(host.gcs.values()) - before)
    values = host.gcs.values()
    assert max(sent_per_poll) == VALUES_PER_SLOT
    assert [v.index for v in values] == list(range(len(PARAMS)))
    assert {v.count for v in values} == {len(PARAMS)}
    assert {v.source for v in values} == {Peer(1, 191)}
    assert {s for _, s in host.gcs.sent} == {Peer(1, 191)}
    assert clock.now - 100.0 == pytest.approx(SLOT_S * (len(PARAMS) / VALUES_PER_SLOT - 1))


def test_reads_by_name_and_index_answer_for_compid_1_and_ignore_other_components(
    tmp_path: Path,
) -> None:
    service, host, clock = _service(tmp_path)
    service.on_message(ParamRequestRead(GCS, Peer(1, 1), "SES_TKOFF_ALT"), clock.now)
    service.on_message(ParamRequestRead(GCS, Peer(1, 0), "", 0), clock.now)
    service.on_message(ParamRequestRead(GCS, Peer(1, 100), "SES_TKOFF_ALT"), clock.now)
    service.on_message(ParamRequestRead(GCS, Peer(2, 1), "SES_TKOFF_ALT"), clock.now)
    service.on_message(ParamRequestRead(GCS, Peer(1, 1), "NOPE"), clock.now)
    values = host.gcs.values()
    assert [(v.param_id, v.value, v.source) for v in values] == [
        ("SES_TKOFF_ALT", 10.0, Peer(1, 1)),
        ("MPC_N", 90.0, Peer(1, 1)),  # every component (0): answered as the autopilot's
    ]


def test_a_refused_set_keeps_the_old_value_sends_it_back_and_says_why(tmp_path: Path) -> None:
    service, host, clock = _service(tmp_path)
    service.on_message(_set("SES_TKOFF_ALT", 5000.0), clock.now)
    service.on_message(_set("SES_TKOFF_ALT", math.nan), clock.now)
    service.on_message(_set("SES_TKOFF_ALT", 11.0, param_type=MAV_PARAM_TYPE_INT32), clock.now)
    service.on_message(_set("NO_SUCH", 1.0), clock.now)
    assert [v.value for v in host.gcs.values()] == [10.0, 10.0, 10.0]
    assert len(host.texts) == 4
    assert host.session.config.takeoff_altitude_m == 10.0
    assert not (tmp_path / "params.json").exists()


def test_an_accepted_set_is_in_force_persisted_and_announced(tmp_path: Path) -> None:
    service, host, clock = _service(tmp_path)
    service.on_message(_set("SES_TKOFF_ALT", 12.5), clock.now)
    assert host.session.config.takeoff_altitude_m == 12.5
    assert host.config.session.takeoff_altitude_m == 12.5
    [value] = host.gcs.values()
    assert (value.param_id, value.value, value.index) == ("SES_TKOFF_ALT", 12.5, 7)
    stored = json.loads((tmp_path / "params.json").read_text())
    assert stored == {"version": 1, "params": {"SES_TKOFF_ALT": 12.5}}
    service.on_message(_set("LNK_HB_TIMEOUT", 2.0), clock.now)
    assert host.safety.heartbeat_timeout_s == 2.0
    assert host.session.heartbeat_timeout_s == 2.0
    service.on_message(_set("SAF_MAX_ALT", 50.0), clock.now)
    assert host.config.safety.max_altitude_m == 120.0  # from the next start
    assert host.gcs.values()[-1].value == 50.0
    assert host.texts == ["SAF_MAX_ALT: in force after a restart"]


def test_in_flight_only_parameters_safe_in_flight_change(tmp_path: Path) -> None:
    service, host, clock = _service(tmp_path)
    host.session.state = SessionState.HOLD
    service.on_message(_set("MPC_N", 50.0), clock.now)
    service.on_message(_set("SES_TKOFF_ALT", 20.0), clock.now)
    assert host.config.mpc.prediction_horizon == 90
    assert host.session.config.takeoff_altitude_m == 20.0
    assert host.texts == ["MPC_N: not while flying"]


def test_a_tick_never_waits_for_an_mpc_rebuild_and_the_swap_waits_for_standby(
    tmp_path: Path,
) -> None:
    release = threading.Event()
    started = threading.Event()

    def slow_build(config: Config) -> FlightController:
        started.set()
        release.wait(10.0)
        return make_flight_controller(config, time.perf_counter)

    service, host, clock = _service(tmp_path, build=slow_build)
    old = host.controller
    begin = time.perf_counter()
    service.on_message(_set("MPC_N", 40.0), clock.now)
    assert started.wait(5.0)
    # the loop goes on while the build runs: every poll returns at once, nothing swapped
    for _ in range(20):
        t0 = time.perf_counter()
        service.poll(clock.now)
        assert time.perf_counter() - t0 < 0.005
    assert time.perf_counter() - begin < 0.5
    assert host.controller is old
    assert host.gcs.values()[-1].value == 40.0  # answered before the build finished
    host.commanding = True  # meanwhile the vehicle took off: no swap under a flight
    release.set()
    service.join(10.0)
    service.poll(clock.now)
    assert host.controller is old
    host.commanding = False
    service.poll(clock.now)
    assert host.controller is not old
    assert host.controller.horizon == 40
    assert service.swaps == 1


def test_restored_values_are_kept_with_a_new_set(tmp_path: Path) -> None:
    service, _host, clock = _service(tmp_path, stored={"MPC_N": 60.0})
    service.on_message(_set("SES_CLIMB_MS", 1.0), clock.now)
    stored = json.loads((tmp_path / "params.json").read_text())["params"]
    assert stored == {"MPC_N": 60.0, "SES_CLIMB_MS": 1.0}


def test_schema_sections_used_declare_bounds_for_every_mapped_field() -> None:
    mapped = {s.field for s in PARAMS if s.section == "mpc"}
    assert all(field_bounds(MPCConfig, name) is not None for name in mapped)
    assert field_bounds(SessionConfig, "takeoff_altitude_m") is not None


def test_the_readme_lists_every_parameter() -> None:
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    for spec in PARAMS:
        assert f"| `{spec.name}` | `{spec.key}" in readme, spec.name


def test_a_failed_rebuild_keeps_the_controller_and_brings_the_old_values_back(
    tmp_path: Path,
) -> None:
    def failing_build(config: Config) -> FlightController:
        raise ValueError("singular")

    service, host, clock = _service(tmp_path, build=failing_build)
    old = host.controller
    service.on_message(_set("MPC_N", 40.0), clock.now)
    service.join(5.0)
    service.poll(clock.now)
    assert host.controller is old
    assert host.config.mpc.prediction_horizon == 90
    assert value_of(service.config, PARAMS[0]) == 90.0
    assert json.loads((tmp_path / "params.json").read_text())["params"] == {"MPC_N": 90.0}
    assert host.texts == ["MPC rebuild failed: old values kept"]
    assert host.gcs.values()[-1].param_id == "MPC_N"  # the ground stations hear the old value
    assert host.gcs.values()[-1].value == 90.0


def test_a_set_whose_controller_fails_its_trial_is_undone(tmp_path: Path) -> None:
    # N = 1000 passes the bounds, but its MPC holds a hover and fails a 1 m step
    # (offboard.core.control.trial): the daemon's builder refuses it, the old values stay
    service, host, clock = _service(tmp_path, build=build_checked_controller)
    old = host.controller
    service.on_message(_set("MPC_N", 1000.0), clock.now)
    assert host.gcs.values()[-1].value == 1000.0  # accepted on the bounds, then built
    service.join(60.0)
    service.poll(clock.now)
    assert host.controller is old
    assert host.config.mpc.prediction_horizon == 90
    assert host.texts == ["MPC rebuild failed: old values kept"]
    assert host.gcs.values()[-1].value == 90.0
    service.on_message(_set("MPC_N", 60.0), clock.now)  # a fit one is swapped in
    service.join(60.0)
    service.poll(clock.now)
    assert host.controller.horizon == 60
