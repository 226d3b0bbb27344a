"""MAVSDK-Python from PyPI sees the vehicle on the map and flies it through the daemon's modes.

The emulator on the ground (``offboard-sim serve --initial ground``, real time) and the daemon
(``offboard run --no-arm``, origin configured) are real processes; MAVSDK listens with
``udpin://``, as a ground station does, and the daemon finds it (``link.gcs_targets``, as it
finds QGroundControl on 14550 by default). Telemetry ``position``, ``home``, ``in_air``,
``landed_state`` and ``flight_mode`` must each deliver within 3 s of MAVSDK finding the
autopilot (the timings are printed); then ``action.arm`` / ``disarm``, ``arm`` and
``takeoff``, ``action.hold`` (and DO_SET_STANDARD_MODE from the project's own client: a mode
the session lacks refused with its reason, POSITION_HOLD accepted), a ``mission_raw`` mission
in global frames (``start_mission``: MAVSDK's PX4 DO_SET_MODE AUTO.MISSION) and
``action.land`` are flown, the flight mode MAVSDK reports following each. Skipped when
``mavsdk`` is not installed.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from offboard.core.geo import GeoPoint, global_from_local_ned
from offboard.mavlink.messages.enums import MAV_RESULT_FAILED
from offboard.operator.link import GroundLink
from offboard_tools.sitl import sitl_processes
from sim.trials import free_udp_port, write_flight_config

mavsdk = pytest.importorskip("mavsdk")
telemetry = pytest.importorskip("mavsdk.plugins.telemetry")
action = pytest.importorskip("mavsdk.plugins.action")
mission_raw = pytest.importorskip("mavsdk.plugins.mission_raw")

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)
DELIVER_S = 3.0
STREAMS = ("position", "home", "in_air", "landed_state", "flight_mode", "armed")
FlightMode = telemetry.telemetry.FlightMode
LandedState = telemetry.telemetry.LandedState
ActionError = action.action.ActionError
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
NAV_WAYPOINT = 16
ALTITUDE_M = 3.0
SET_STANDARD_MODE = 262
COMMAND = {"resend_s": 1.0, "timeout_s": 3.0}


class Watch:
    """The latest value of each MAVSDK telemetry stream, and when each first came."""

    def __init__(self, plugin: Any, streams: tuple[str, ...]) -> None:
        self._cond = threading.Condition()
        self.start_s = time.monotonic()
        self.first_s: dict[str, float] = {}
        self.last: dict[str, Any] = {}
        self.modes: list[Any] = []
        for name in streams:
            getattr(plugin, f"subscribe_{name}")(self._callback(name))

    def _callback(self, name: str) -> Callable[[Any, Any], None]:
        def on_value(value: Any, _: Any) -> None:
            with self._cond:
                self.first_s.setdefault(name, time.monotonic() - self.start_s)
                self.last[name] = value
                if name == "flight_mode" and (not self.modes or self.modes[-1] != value):
                    self.modes.append(value)
                self._cond.notify_all()

        return on_value

    def wait(
        self, what: str, predicate: Callable[[dict[str, Any]], bool], timeout_s: float
    ) -> None:
        with self._cond:
            if not self._cond.wait_for(lambda: predicate(self.last), timeout_s):
                raise AssertionError(f"not within {timeout_s} s: {what}; last {self.last}")


def retried(call: Callable[[], None], timeout_s: float) -> None:
    """An action the daemon answers 'not yet' (TEMPORARILY_REJECTED) while its command stream
    has not run long enough; any other refusal fails at once."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            call()
            return
        except ActionError as err:
            if "TEMPORARILY_REJECTED" not in str(err).upper() or time.monotonic() > deadline:
                raise
            time.sleep(0.3)


@dataclass(frozen=True)
class Ports:
    gcs: int
    """The daemon's udpin GCS port (our own client speaks there)."""
    mavsdk: int
    """Where MAVSDK listens (``udpin://``, as a ground station does): a ``link.gcs_targets``
    entry of the daemon, which sends there first."""


@pytest.fixture
def ports(tmp_path: Path) -> Iterator[Ports]:
    mavsdk_port = free_udp_port()
    config = write_flight_config(
        tmp_path / "offboard.yaml",
        tmp_path / "logs",
        {
            "mission": {
                "home_latitude_deg": ORIGIN.lat_deg,
                "home_longitude_deg": ORIGIN.lon_deg,
                "home_altitude_m": ORIGIN.alt_m,
            },
            "session": {"takeoff_altitude_m": ALTITUDE_M},
            "link": {"gcs_targets": [f"127.0.0.1:{mavsdk_port}"]},
        },
    )
    port = free_udp_port()
    with sitl_processes(
        config,
        tmp_path,
        duration_s=1e5,
        max_wall_s=120.0,
        lockstep=False,
        emulator_args=("--initial", "ground"),
        daemon_args=("--no-arm", "--gcs-url", f"udpin:127.0.0.1:{port}"),
        capture_daemon_stdout=False,
    ):
        yield Ports(port, mavsdk_port)


def _waypoint(seq: int, north_m: float, east_m: float) -> Any:
    p = global_from_local_ned(ORIGIN, north_m, east_m, 0.0)
    return mission_raw.mission_raw.MissionItem(
        seq, FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT, 1 if seq == 0 else 0, 1,
        0.0, 0.3, 0.0, float("nan"), round(p.lat_deg * 1e7), round(p.lon_deg * 1e7),
        ALTITUDE_M, 0,
    )  # fmt: skip


def test_mavsdk_sees_the_map_and_flies_the_modes(ports: Ports) -> None:
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    try:
        connect_s = time.monotonic()
        # udpin, as a ground station listens: the daemon sends there (its gcs_targets)
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{ports.mavsdk}") == 0
        system = sdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK found no autopilot on the daemon's GCS link"
        found_s = time.monotonic() - connect_s
        watch = Watch(telemetry.Telemetry(system), STREAMS)
        watch.wait("every stream", lambda last: set(STREAMS) <= set(last), DELIVER_S)
        timings = ", ".join(
            f"{n} {watch.first_s[n]:.2f} s ({found_s + watch.first_s[n]:.2f} s)" for n in STREAMS
        )
        print(
            f"\nMAVSDK udpin: autopilot found {found_s:.2f} s after add_any_connection; first "
            f"value after subscribing (after connecting): {timings}"
        )
        assert all(watch.first_s[n] <= DELIVER_S for n in STREAMS)
        home = watch.last["home"]
        assert (home.latitude_deg, home.longitude_deg) == pytest.approx(
            (ORIGIN.lat_deg, ORIGIN.lon_deg), abs=1e-7
        )
        # UNKNOWN until the daemon has the vehicle (its session is disconnected before that)
        watch.wait(
            "on the ground, flight mode READY",
            lambda last: (
                last.get("landed_state") == LandedState.ON_GROUND
                and last.get("flight_mode") == FlightMode.READY
            ),
            DELIVER_S,
        )
        assert watch.last["in_air"] is False

        plugin = action.Action(system)
        raw = mission_raw.MissionRaw(system)
        raw.upload_mission([_waypoint(0, 3.0, 0.0), _waypoint(1, 3.0, 3.0)])
        retried(plugin.arm, 10.0)
        watch.wait("armed", lambda last: last["armed"] is True, 3.0)
        plugin.disarm()
        watch.wait("disarmed", lambda last: last["armed"] is False, 3.0)
        retried(plugin.arm, 10.0)
        plugin.set_takeoff_altitude(ALTITUDE_M)  # MAVSDK's own: NAV_TAKEOFF param7, m
        plugin.takeoff()
        watch.wait("in the air", lambda last: last["in_air"] is True, 5.0)
        watch.wait(
            "hold after the takeoff", lambda last: last["flight_mode"] == FlightMode.HOLD, 15.0
        )
        watch.wait(
            f"{ALTITUDE_M} m above home (on the map)",
            lambda last: abs(last["position"].relative_altitude_m - ALTITUDE_M) < 0.3,
            5.0,
        )
        plugin.hold()
        assert watch.last["flight_mode"] == FlightMode.HOLD
        with GroundLink(f"udpout:127.0.0.1:{ports.gcs}") as ours:  # what MAVSDK does not send
            refused = ours.command(SET_STANDARD_MODE, (5.0,), **COMMAND, settle_s=0.3)
            assert refused.result == MAV_RESULT_FAILED  # the standard modes service's answer
            assert refused.reason is not None
            assert refused.reason.startswith("standard mode 5 not supported")
            assert ours.command(SET_STANDARD_MODE, (1.0,), **COMMAND).accepted  # POSITION_HOLD

        raw.start_mission()
        watch.wait("mission", lambda last: last["flight_mode"] == FlightMode.MISSION, 3.0)
        end = global_from_local_ned(ORIGIN, 3.0, 3.0, 0.0)

        def at_the_last_waypoint(last: dict[str, Any]) -> bool:
            p = last["position"]
            return (
                abs(p.latitude_deg - end.lat_deg) < 3e-6  # 0.33 m
                and abs(p.longitude_deg - end.lon_deg) < 4.5e-6  # 0.33 m at 47 deg
            )

        watch.wait("at the last waypoint (on the map)", at_the_last_waypoint, 25.0)

        plugin.land()
        watch.wait("landing", lambda last: last["flight_mode"] == FlightMode.LAND, 3.0)
        watch.wait(
            "on the ground", lambda last: last["landed_state"] == LandedState.ON_GROUND, 20.0
        )
        watch.wait("disarmed after landing", lambda last: last["armed"] is False, 10.0)
        print(f"flight modes MAVSDK reported: {[m.name for m in watch.modes]}")
        modes = watch.modes
        if modes[:1] == [FlightMode.UNKNOWN]:  # heard before the daemon had its vehicle
            modes = modes[1:]
        assert modes == [
            FlightMode.READY, FlightMode.TAKEOFF, FlightMode.HOLD, FlightMode.MISSION,
            FlightMode.LAND, FlightMode.READY,
        ]  # fmt: skip
    finally:
        sdk.destroy()
