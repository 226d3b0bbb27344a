"""The command lines' shared error handling: messages and exit codes."""

from __future__ import annotations

import argparse

import pytest

from offboard.cliutil import EXIT_ERROR, EXIT_INTERRUPTED, Command, Failure, run_cli, run_command
from offboard.errors import ConfigError, OffboardError


def parser_running(func: Command) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tool")
    parser.set_defaults(func=func)
    return parser


def raises(error: BaseException) -> Command:
    def func(args: argparse.Namespace) -> int:
        raise error

    return func


def test_the_command_exit_code_is_returned() -> None:
    assert run_cli(parser_running(lambda args: 7), [], "tool") == 7


def test_an_offboard_error_prints_prog_error_and_exits_1(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert run_cli(parser_running(raises(OffboardError("boom"))), [], "tool x") == EXIT_ERROR
    assert capsys.readouterr().err == "tool x: error: boom\n"


def test_ctrl_c_exits_130_quietly(capsys: pytest.CaptureFixture[str]) -> None:
    assert run_cli(parser_running(raises(KeyboardInterrupt())), [], "tool") == EXIT_INTERRUPTED
    assert capsys.readouterr().err == ""


def test_command_failures_come_first_in_order(capsys: pytest.CaptureFixture[str]) -> None:
    failures = (Failure((ConfigError,), "bad config", 5, new_line=True),)
    args = argparse.Namespace()
    assert run_command(raises(ConfigError("k")), args, "tool", failures) == 5
    assert capsys.readouterr().err == "\ntool: bad config: k\n"
    assert run_command(raises(OffboardError("o")), args, "tool", failures) == EXIT_ERROR
    assert capsys.readouterr().err == "tool: error: o\n"


def test_other_exceptions_are_not_swallowed() -> None:
    with pytest.raises(ValueError, match="bug"):
        run_cli(parser_running(raises(ValueError("bug"))), [], "tool")
