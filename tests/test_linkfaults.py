"""The emulator's link faults: the queue (loss, jitter, order, seed), the config, the shell."""

from __future__ import annotations

import dataclasses
import socket
import threading
import time

import pytest

from offboard.config import Config
from offboard.errors import ConfigError
from offboard.mavlink.codec import DatagramParser
from sim.config import EmulatorConfig
from sim.emulator import Emulator
from sim.linkfaults import FaultyQueue, LinkFaults
from sim.serve import emulator_config, register


def _offer_all(queue: FaultyQueue, count: int, spacing_s: float = 0.01) -> list[tuple[float, int]]:
    """Offer ``count`` numbered datagrams ``spacing_s`` apart; (due time, number) of each kept."""
    for i in range(count):
        queue.offer(i.to_bytes(4, "big"), i * spacing_s)
    out: list[tuple[float, int]] = []
    t = 0.0
    while len(queue):
        due = queue.next_due_s()
        assert due is not None
        t = max(t, due)
        out += [(t, int.from_bytes(d, "big")) for d in queue.due(t)]
    return out


def test_loss_fraction_and_order_kept() -> None:
    queue = FaultyQueue(LinkFaults(loss=0.2, jitter_max_s=0.03, seed=7))
    kept = _offer_all(queue, 5000)
    assert queue.offered == 5000
    assert queue.dropped == 5000 - len(kept)
    assert 0.18 < queue.dropped / 5000 < 0.22
    numbers = [n for _, n in kept]
    assert numbers == sorted(numbers)  # never reordered
    delays = [due - n * 0.01 for due, n in kept]
    assert min(delays) >= 0.0
    # Order is kept by holding a datagram behind a later-due predecessor: bounded by one
    # jitter span plus the spacing it can catch up.
    assert max(delays) <= 0.03 + 1e-9
    assert sum(delays) / len(delays) > 0.01  # the jitter is really there


def test_seeded_and_deterministic() -> None:
    a = _offer_all(FaultyQueue(LinkFaults(0.3, 0.02, seed=3)), 500)
    b = _offer_all(FaultyQueue(LinkFaults(0.3, 0.02, seed=3)), 500)
    c = _offer_all(FaultyQueue(LinkFaults(0.3, 0.02, seed=4)), 500)
    assert a == b
    assert a != c


def test_nothing_due_before_its_time() -> None:
    queue = FaultyQueue(LinkFaults(0.0, 0.05, seed=1))
    queue.offer(b"x", 1.0)
    due = queue.next_due_s()
    assert due is not None
    assert 1.0 <= due <= 1.05
    assert queue.due(due - 1e-6) == []
    assert queue.due(due) == [b"x"]
    assert queue.next_due_s() is None


def test_config_ranges_and_lockstep_refuses_jitter() -> None:
    with pytest.raises(ConfigError, match="link_loss"):
        EmulatorConfig(link_loss=0.95)
    with pytest.raises(ConfigError, match="link_jitter_max_s"):
        EmulatorConfig(link_jitter_max_s=0.6)
    with pytest.raises(ConfigError, match="lockstep"):
        EmulatorConfig(clock="lockstep", link_jitter_max_s=0.01)
    EmulatorConfig(clock="lockstep", link_loss=0.2)  # loss works in lockstep
    with pytest.raises(ConfigError, match="real-time clock"):
        Emulator(Config(), EmulatorConfig(link_jitter_max_s=0.01), lockstep=True).close()


def _serve_args(*argv: str) -> EmulatorConfig:
    import argparse

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    return emulator_config(parser.parse_args(["serve", *argv]))


def test_command_line_options() -> None:
    emu = _serve_args(
        "--link-loss", "0.2", "--link-jitter-ms", "30", "--uplink-loss", "0.1", "--link-seed", "5"
    )
    assert (emu.link_loss, emu.link_jitter_max_s) == (0.2, pytest.approx(0.03))
    assert (emu.uplink_loss, emu.uplink_jitter_max_s, emu.link_seed) == (0.1, 0.0, 5)
    with pytest.raises(ConfigError, match="link_jitter_max_s"):
        _serve_args("--lockstep", "--link-jitter-ms", "5")


def test_real_time_emulator_drops_and_delays_its_telemetry() -> None:
    """Over UDP: with loss 0.5 about half the telemetry arrives, the stream keeps its order."""
    emu_config = dataclasses.replace(
        EmulatorConfig(listen_url="udpin:127.0.0.1:0"),
        telemetry_rate_hz=100.0,
        link_loss=0.5,
        link_jitter_max_s=0.02,
        link_seed=11,
    )
    emulator = Emulator(Config(), emu_config)
    thread = threading.Thread(target=emulator.run, daemon=True)
    thread.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.settimeout(2.0)
        sock.sendto(b"hello", ("127.0.0.1", emulator.port))  # become a peer
        parser = DatagramParser()
        stamps: list[int] = []
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            data = sock.recv(65535)
            for msg in parser.parse(data).messages:
                if msg.get_type() == "ATTITUDE":
                    stamps.append(int(msg.time_boot_ms))
    finally:
        emulator.stop()
        thread.join(5.0)
        emulator.close()
        sock.close()
    assert not thread.is_alive()
    assert stamps == sorted(stamps)
    # 100 Hz for ~1.5 s, half of it dropped: clearly fewer than sent, clearly some.
    assert 30 <= len(stamps) <= 110
    assert emulator.downlink.dropped > 0.3 * emulator.downlink.offered
