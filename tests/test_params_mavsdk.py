"""The parameter protocol end to end: MAVSDK-Python from PyPI against the daemon and the
emulator as real processes over UDP.

MAVSDK reads every parameter, reads and sets one, and is refused a bad set (unknown name,
out of bounds, NaN, wrong type: those last two through pymavlink, which MAVSDK cannot send)
with the old value kept; the value set survives a restart of the daemon. Each MAVSDK call's
time is printed (``pytest -s tests/test_params_mavsdk.py``). Skipped without ``mavsdk``.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from offboard.core.params.table import PARAMS
from tests.loop_harness import Proc, start_daemon, start_emulator, summary_of, write_config

mavsdk = pytest.importorskip("mavsdk")
param_plugin = pytest.importorskip("mavsdk.plugins.param")

CALL_LIMIT_S = 3.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
    return port


class Rig:
    """An emulator and a daemon (restartable) sharing a state directory."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.emulator, self.vehicle_port = start_emulator(lockstep=False)
        self.gcs_port = _free_udp_port()
        self.mavsdk_port = _free_udp_port()
        """Where MAVSDK listens (``udpin://``, as a ground station does): the daemon sends
        there first (a ``link.gcs_targets`` entry)."""
        self.config = write_config(
            tmp_path / "offboard.yaml",
            {
                "link": {
                    "gcs_url": f"udpin:127.0.0.1:{self.gcs_port}",
                    "gcs_targets": [f"127.0.0.1:{self.mavsdk_port}"],
                },
                "session": {"takeoff_altitude_m": 10.0},
                "mission": {"storage_path": str(tmp_path / "state" / "mission.json")},
            },
        )
        self.daemon: Proc | None = None

    def start_daemon(self) -> None:
        self.daemon = start_daemon(
            self.config, self.vehicle_port, self.tmp_path / "logs", extra=("--no-arm",)
        )

    def stop_daemon(self) -> dict[str, Any]:
        """Stop the daemon; its run summary."""
        if self.daemon is None:
            return {}
        daemon, self.daemon = self.daemon, None
        daemon.stop(10.0)
        return summary_of(daemon, 5.0)

    def close(self) -> None:
        self.stop_daemon()
        self.emulator.stop(10.0)


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    setup = Rig(tmp_path)
    try:
        setup.start_daemon()
        yield setup
    finally:
        setup.close()


def timed(label: str, call: Any, *args: Any) -> Any:
    start = time.monotonic()
    result = call(*args)
    elapsed = time.monotonic() - start
    print(f"mavsdk {label}: {elapsed:.3f} s")
    assert elapsed < CALL_LIMIT_S, f"{label} took {elapsed:.2f} s"
    return result


def connect(port: int) -> tuple[Any, Any]:
    """MAVSDK listening on ``port`` (``udpin://``) for the daemon that sends there."""
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    assert sdk.add_any_connection(f"udpin://127.0.0.1:{port}") == 0
    system = sdk.first_autopilot(15.0)
    assert system is not None, "MAVSDK found no autopilot on the daemon's GCS link"
    return sdk, param_plugin.Param(system)


def pymavlink_set(port: int, name: str, value: float, param_type: int) -> tuple[float, str]:
    """A raw PARAM_SET; returns the PARAM_VALUE answered and the STATUSTEXT that came."""
    link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
    )
    try:
        link.mav.heartbeat_send(6, 8, 0, 0, 0)
        link.mav.param_set_send(1, 1, name.encode(), value, param_type)
        got_value, text = math.nan, ""
        deadline = time.monotonic() + CALL_LIMIT_S
        while time.monotonic() < deadline and (math.isnan(got_value) or not text):
            msg = link.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                got_value = float(msg.param_value)
            elif msg.get_type() == "STATUSTEXT" and name in msg.text:
                text = msg.text
        return got_value, text
    finally:
        link.close()


def pymavlink_list(port: int) -> tuple[dict[str, float], set[int], float]:
    """QGC's first request: PARAM_REQUEST_LIST to every component (compid 0); returns the
    values, the senders' compids and the time the whole list took, s."""
    link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
    )
    try:
        link.mav.heartbeat_send(6, 8, 0, 0, 0)
        start = time.monotonic()
        link.mav.param_request_list_send(1, 0)
        values: dict[str, float] = {}
        senders: set[int] = set()
        while time.monotonic() - start < CALL_LIMIT_S and len(values) < len(PARAMS):
            msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if msg is not None:
                assert msg.param_count == len(PARAMS)
                values[msg.param_id] = float(msg.param_value)
                senders.add(msg.get_srcComponent())
        return values, senders, time.monotonic() - start
    finally:
        link.close()


def test_mavsdk_reads_sets_and_is_refused_and_values_survive_a_restart(rig: Rig) -> None:
    sdk, param = connect(rig.mavsdk_port)
    try:
        everything = timed("get_all_params", param.get_all_params)
        names = {p.name for p in everything.float_params} | {p.name for p in everything.int_params}
        assert names == {spec.name for spec in PARAMS}
        assert timed("get_param_float", param.get_param_float, "SES_TKOFF_ALT") == 10.0
        timed("set_param_float", param.set_param_float, "SES_TKOFF_ALT", 12.5)
        assert timed("get_param_float (after set)", param.get_param_float, "SES_TKOFF_ALT") == 12.5
        # N = 300: built on a worker thread, tried and swapped in (the daemon is not
        # commanding); test_params.py's blocked build is what shows that no tick waits for
        # one, and that N = 1000, which fails its trial, is undone
        timed("set_param_float MPC_N", param.set_param_float, "MPC_N", 300.0)
        assert rig.daemon is not None
        rig.daemon.stderr.wait_for(lambda line: "controller rebuilt" in line, 10.0)
        for name, value in (("NO_SUCH_PARAM", 1.0), ("SES_TKOFF_ALT", 5000.0)):
            with pytest.raises(param_plugin.ParamError):
                param.set_param_float(name, value)
        assert param.get_param_float("SES_TKOFF_ALT") == 12.5
    finally:
        sdk.destroy()
    # NaN and a wrong type: refused, the old value sent back, a STATUSTEXT says why
    value, text = pymavlink_set(rig.gcs_port, "SES_TKOFF_ALT", math.nan, 9)
    assert value == 12.5
    assert "refused" in text
    value, text = pymavlink_set(rig.gcs_port, "SES_TKOFF_ALT", 11.0, 6)
    assert value == 12.5
    assert "expected REAL32" in text
    values, senders, took_s = pymavlink_list(rig.gcs_port)
    print(f"pymavlink PARAM_REQUEST_LIST (compid 0, as QGC): {len(values)} in {took_s:.3f} s")
    assert len(values) == len(PARAMS)
    assert values["SES_TKOFF_ALT"] == 12.5
    assert senders == {1}
    path = rig.tmp_path / "state" / "params.json"
    stored = json.loads(path.read_text())
    assert stored["params"] == {"SES_TKOFF_ALT": 12.5, "MPC_N": 300.0}
    summary = rig.stop_daemon()
    print(f"daemon ticks {summary['ticks']}, jitter max {summary['jitter_max_ms']} ms, "
          f"overruns {summary['overruns']}")  # fmt: skip
    # (printed, not asserted: on a loaded 2-core machine a run may miss periods for reasons
    # of its own, and a 40 ms build on the loop thread would not miss one either)
    rig.start_daemon()
    sdk, param = connect(rig.mavsdk_port)
    try:
        assert timed("get_param_float (restart)", param.get_param_float, "SES_TKOFF_ALT") == 12.5
        assert param.get_param_float("MPC_N") == 300.0
    finally:
        sdk.destroy()
    # a corrupt file: reported and ignored, the config file's values in force
    rig.stop_daemon()
    path.write_text("{torn", encoding="utf-8")
    rig.start_daemon()
    assert rig.daemon is not None
    rig.daemon.stderr.wait_for(lambda line: "unusable parameter file" in line, 10.0)
    values, _, _ = pymavlink_list(rig.gcs_port)
    assert values["SES_TKOFF_ALT"] == 10.0
    assert values["MPC_N"] == 90.0
