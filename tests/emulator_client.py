"""A plain pymavlink client of the emulator, and an in-process emulator fixture helper.

Not a test module: shared by ``test_emulator*.py``. Every wait is bounded by a timeout and
sleeps in pymavlink's ``select`` (``recv_match(blocking=True, timeout=...)``).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

os.environ["MAVLINK20"] = "1"  # before pymavlink.mavutil picks its dialect

from pymavlink import mavutil

from offboard.config import Config
from offboard.mavlink.motors import GROUP_MOTOR_SPEED, encode_controls
from sim.config import EmulatorConfig
from sim.emulator import Emulator

mavutil.set_dialect("common")
mavlink = mavutil.mavlink

DAEMON_COMPONENT = 191
ARM = 400


class Client:
    """A pymavlink ``udpout`` client with explicit source ids (1/191 by default)."""

    def __init__(self, port: int, system_id: int = 1, component_id: int = DAEMON_COMPONENT):
        self.conn: Any = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}",
            source_system=system_id,
            source_component=component_id,
            dialect="common",
        )
        self.mav: Any = self.conn.mav
        self.texts: list[Any] = []
        """Every STATUSTEXT received so far."""

    def hello(self) -> None:
        """A HEARTBEAT, so that the emulator knows where to send."""
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )

    def recv(
        self,
        kind: str | list[str],
        timeout_s: float = 2.0,
        where: Callable[[Any], bool] | None = None,
    ) -> Any:
        """The next message of ``kind`` satisfying ``where``; raises TimeoutError."""
        kinds = {kind} if isinstance(kind, str) else set(kind)
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no {kind} within {timeout_s} s")
            msg = self.conn.recv_match(blocking=True, timeout=left)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                self.texts.append(msg)
            if msg.get_type() in kinds and (where is None or where(msg)):
                return msg

    def text(self, needle: str, timeout_s: float = 2.0) -> Any:
        """The first STATUSTEXT containing ``needle``, already received or coming."""
        for msg in self.texts:
            if needle in msg.text:
                return msg
        return self.recv("STATUSTEXT", timeout_s, lambda m: needle in m.text)

    def connect(self, timeout_s: float = 3.0) -> Any:
        """Say hello until a HEARTBEAT comes back; return it."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.hello()
            try:
                return self.recv("HEARTBEAT", timeout_s=0.3)
            except TimeoutError:
                if time.monotonic() > deadline:
                    raise

    def command(self, command: int, *params: float, target: tuple[int, int] = (1, 1)) -> Any:
        """COMMAND_LONG; returns its COMMAND_ACK."""
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.mav.command_long_send(target[0], target[1], command, 0, *p)
        return self.recv("COMMAND_ACK", where=lambda m: m.command == command)

    def arm(self, arm: bool = True, force: bool = False) -> Any:
        """Arm or disarm; returns the COMMAND_ACK (an arm needs a live command stream first:
        :meth:`Lockstep.idle`, :meth:`stream_idle`)."""
        return self.command(ARM, 1.0 if arm else 0.0, 21196.0 if force else 0.0)

    def stream_idle(self, sim_s: float = 0.6, timeout_s: float = 5.0) -> int:
        """Real time: answer each ATTITUDE with an idle command stamped with it, for ``sim_s``
        of sim time (the stream arming needs); returns the last stamp, us."""
        first = self.recv("ATTITUDE", timeout_s)
        stamp = first.time_boot_ms * 1000
        while True:
            self.motors([0.0] * 4, stamp)
            attitude = self.recv("ATTITUDE", timeout_s)
            stamp = max(stamp, attitude.time_boot_ms * 1000)
            if attitude.time_boot_ms - first.time_boot_ms >= sim_s * 1000:
                self.motors([0.0] * 4, stamp)
                return stamp

    def motors(
        self,
        omega_rad_s: list[float],
        stamp_us: int,
        target: tuple[int, int] = (1, 1),
        mode: str = "motor_speed",
    ) -> None:
        """SET_ACTUATOR_CONTROL_TARGET with motor speeds (rad/s by default)."""
        if mode == "motor_speed":
            controls = encode_controls(omega_rad_s, "motor_speed", (0, 1, 2, 3), (471.24,) * 4)
            group = GROUP_MOTOR_SPEED
        else:
            controls = list(omega_rad_s) + [0.0] * 4
            group = 0
        self.mav.set_actuator_control_target_send(stamp_us, group, target[0], target[1], controls)

    def state(self, timeout_s: float = 2.0) -> tuple[Any, Any]:
        """The next ATTITUDE and the LOCAL_POSITION_NED with the same time_boot_ms."""
        attitude = self.recv("ATTITUDE", timeout_s)
        position = self.recv(
            "LOCAL_POSITION_NED", timeout_s, lambda m: m.time_boot_ms == attitude.time_boot_ms
        )
        return attitude, position

    def close(self) -> None:
        self.conn.close()


def config_with(**emulator: Any) -> EmulatorConfig:
    """The default emulator config with some fields changed (port 0 by default)."""
    fields = {"listen_url": "udpin:127.0.0.1:0", **emulator}
    return EmulatorConfig(**fields)


@contextmanager
def running(emulator_config: EmulatorConfig, **kwargs: Any) -> Iterator[Emulator]:
    """An emulator of the default vehicle serving in a thread; stopped and joined on exit."""
    emulator = Emulator(Config(), emulator_config, **kwargs)
    thread = threading.Thread(target=emulator.run, name="emulator", daemon=True)
    thread.start()
    try:
        yield emulator
    finally:
        emulator.stop()
        thread.join(timeout=5.0)
        alive = thread.is_alive()
        emulator.close()
        if alive:
            raise RuntimeError("emulator thread did not stop")


class Lockstep:
    """Drives a lockstep emulator one step at a time: read the state, send the command."""

    def __init__(self, client: Client):
        self.client = client
        self.last_ms = -1

    def idle(self, steps: int = 11) -> tuple[Any, Any]:
        """Answer ``steps`` states with idle commands (11: the 0.5 s stream arming needs, in
        50 ms steps, and the state it is asked in); the last state answered."""
        out = None
        for _ in range(steps):
            out = self.step([0.0] * 4)
        if out is None:
            raise ValueError("steps must be >= 1")
        return out

    def step(self, omega_rad_s: list[float] | None, timeout_s: float = 2.0) -> tuple[Any, Any]:
        """Wait for the next new state; answer it with ``omega_rad_s`` (or stay silent)."""
        while True:
            attitude, position = self.client.state(timeout_s)
            if attitude.time_boot_ms > self.last_ms:
                break
        self.last_ms = attitude.time_boot_ms
        if omega_rad_s is not None:
            self.client.motors(omega_rad_s, attitude.time_boot_ms * 1000)
        return attitude, position
