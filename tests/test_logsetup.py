"""Log formats: JSON lines as before, and a text format that keeps the fields."""

from __future__ import annotations

import json
import logging
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from offboard.core.safety import Verdict
from offboard.io.logsetup import (
    JsonFormatter,
    LogSetupError,
    TextFormatter,
    log_fields,
    setup_logging,
)
from tests.loop_harness import write_config

CREATED_S = 1765000000.123456  # 2025-12-06T05:46:40.123456Z


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def record(msg: str, **fields: object) -> logging.LogRecord:
    rec = logging.LogRecord("offboard.test", logging.WARNING, __file__, 1, msg, None, None)
    rec.created = CREATED_S
    rec.fields = fields
    return rec


def test_json_lines_are_unchanged() -> None:
    line = JsonFormatter().format(
        record("transition", kind="verdict", to=Verdict.HANDOVER, state_age_s=None, n=3)
    )
    assert line == (
        '{"time": 1765000000.123456, "level": "warning", "logger": "offboard.test", '
        '"msg": "transition", "kind": "verdict", "to": "handover", "state_age_s": null, "n": 3}'
    )


def test_json_lines_are_strict_json_with_nan_and_infinities() -> None:
    line = JsonFormatter().format(
        record("parameter refused", value=float("nan"), pair=[1.0, float("-inf")], x=2.5)
    )
    data = json.loads(line, parse_constant=lambda name: pytest.fail(f"{name} in {line}"))
    assert data["value"] == "nan"
    assert data["pair"] == [1.0, "-inf"]
    assert data["x"] == 2.5


def test_text_lines_keep_every_field() -> None:
    line = TextFormatter().format(
        record(
            "transition",
            kind="verdict",
            to=Verdict.HANDOVER,
            reason="state stale for 3 periods",
            state_age_s=None,
            monotonic_s=12.5,
            armed=True,
            ticks=42,
            empty="",
            eq="a=b",
            quote='say "hi"',
            motors=[1.5, 2],
        )
    )
    assert line == (
        "2025-12-06T05:46:40.123Z WARNING offboard.test transition kind=verdict to=handover "
        'reason="state stale for 3 periods" state_age_s=null monotonic_s=12.5 armed=true '
        'ticks=42 empty="" eq="a=b" quote="say \\"hi\\"" motors=[1.5,2]'
    )


def test_a_quoted_text_value_reads_back_as_json() -> None:
    line = TextFormatter().format(record("m", text="Stored mission unusable\n(line 2)"))
    quoted = line.split(" text=", 1)[1]
    assert "\n" not in line
    assert json.loads(quoted) == "Stored mission unusable\n(line 2)"


def test_a_record_without_fields_and_with_a_traceback() -> None:
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        rec = logging.LogRecord(
            "offboard.x", logging.ERROR, __file__, 1, "failed %d", (7,), sys.exc_info()
        )
    rec.created = CREATED_S
    first, *rest = TextFormatter().format(rec).split("\n")
    assert first == "2025-12-06T05:46:40.123Z ERROR offboard.x failed 7"
    assert rest[-1] == "RuntimeError: boom"
    assert json.loads(JsonFormatter().format(rec))["exc"].endswith("RuntimeError: boom")


def test_log_fields_is_the_extra_both_formatters_read() -> None:
    logger = logging.getLogger("offboard.test.fields")
    seen: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, rec: logging.LogRecord) -> None:
            seen.append(rec)

    logger.addHandler(Keep())
    logger.propagate = False
    logger.warning("hello", extra=log_fields(command="MAV_CMD_MISSION_START"))
    assert TextFormatter().format(seen[0]).endswith(" hello command=MAV_CMD_MISSION_START")


def test_bad_level_or_format_is_refused_and_changes_nothing() -> None:
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    with pytest.raises(LogSetupError, match="log level 'loud'"):
        setup_logging("loud", "json")
    with pytest.raises(LogSetupError, match="log format 'xml'"):
        setup_logging("info", "xml")
    assert root.handlers == handlers
    assert root.level == level


def test_the_daemon_logs_its_fields_in_text(tmp_path: Path) -> None:
    config = write_config(
        tmp_path / "offboard.yaml",
        {"link": {"gcs_url": "none"}, "mission": {"storage_path": str(tmp_path / "m.json")}},
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "offboard.daemon.run",
            "--config",
            str(config),
            "--vehicle-url",
            f"udpout:127.0.0.1:{free_udp_port()}",
            "--log-dir",
            str(tmp_path / "logs"),
            "--max-wall",
            "0.3",
            "--log-format",
            "text",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    stamp = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z"
    starting = next(line for line in lines if " starting " in line)
    assert re.fullmatch(
        rf"{stamp} INFO offboard\.daemon\.loop starting clock=realtime "
        r"vehicle=udpout:127\.0\.0\.1:\d+ vehicle_port=\d+ gcs_port=null arm_on_start=false",
        starting,
    ), starting
    stopped = next(line for line in lines if " stopped " in line)
    assert re.fullmatch(
        rf"{stamp} INFO offboard\.daemon\.run stopped ticks=\d+ reason=limit", stopped
    )
