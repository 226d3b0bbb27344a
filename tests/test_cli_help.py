"""What ``--help`` shows a user, for every command of ``offboard`` and ``offboard-sim``:
plain text (no reStructuredText), a help text for every argument, every option's default."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

import pytest

from offboard.cli import build_parser
from offboard.cliutil import HelpFormatter, plain_text
from sim.cli import build_parser as sim_parser
from sim.experiments.runner import ALL, EXPERIMENTS, STUDIES

MARKUP = re.compile(r"``|:(class|func|mod|meth|data|attr):`")


def parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """Every parser of both command lines, by its command line."""

    def walk(
        path: str, parser: argparse.ArgumentParser
    ) -> Iterator[tuple[str, argparse.ArgumentParser]]:
        yield path, parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    if sub.prog.endswith(name):  # aliases are the same parser
                        yield from walk(f"{path} {name}", sub)

    yield from walk("offboard", build_parser())
    yield from walk("offboard-sim", sim_parser()[0])


PARSERS = dict(parsers())


def arguments(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in parser._actions
        if not isinstance(a, argparse._HelpAction | argparse._VersionAction)
    ]


def test_the_walk_finds_the_commands() -> None:
    for command in ("offboard run", "offboard mission helix", "offboard-sim serve"):
        assert command in PARSERS
    assert len(PARSERS) > 30


@pytest.mark.parametrize("command", sorted(PARSERS))
def test_help_is_plain_text(command: str) -> None:
    text = PARSERS[command].format_help()
    assert not MARKUP.search(text), text


@pytest.mark.parametrize("command", sorted(PARSERS))
def test_every_argument_has_a_help_text(command: str) -> None:
    missing = []
    for action in arguments(PARSERS[command]):
        if isinstance(action, argparse._SubParsersAction):  # its subcommands each have one
            missing += [c.dest for c in action._choices_actions if not c.help]
        elif not action.help:
            missing.append(action.dest)
    assert missing == []


@pytest.mark.parametrize("command", sorted(PARSERS))
def test_every_option_shows_its_default(command: str) -> None:
    parser = PARSERS[command]
    formatter = parser._get_formatter()
    assert isinstance(formatter, HelpFormatter)
    for action in arguments(parser):
        default = action.default
        if default in (None, "", argparse.SUPPRESS) or isinstance(default, bool):
            continue
        if isinstance(action, argparse._SubParsersAction) or not action.option_strings:
            continue
        text = formatter._expand_help(action)
        assert "default" in text, f"{command} {action.option_strings[0]}: {text}"
        if "%(default)" in (formatter._get_help_string(action) or ""):
            assert str(default) in text


def test_the_defaults_appear_in_the_rendered_help() -> None:
    text = PARSERS["offboard mission upload"].format_help()
    assert "(default: 1.5)" in " ".join(text.split())
    watch = " ".join(PARSERS["offboard mission watch"].format_help().split())
    assert "(default: 600.0)" in watch


def test_the_helix_centre_default_is_explained_for_any_radius() -> None:
    text = " ".join(PARSERS["offboard mission helix"].format_help().split())
    assert "default -2.0" in text
    assert "north R - 2" in text


def test_the_experiment_help_describes_every_name() -> None:
    text = PARSERS["offboard-sim experiment"].format_help()
    names = [*EXPERIMENTS, ALL, *STUDIES]
    for name in names:
        assert re.search(rf"^  {name} +\S", text, re.MULTILINE), name
    for experiment in EXPERIMENTS.values():
        assert experiment.title in text


def test_plain_text_drops_the_markup() -> None:
    assert plain_text("``offboard run``: a :class:`~offboard.errors.OffboardError`") == (
        "offboard run: a OffboardError"
    )
    assert plain_text("see :func:`sim.trials.run`") == "see sim.trials.run"
