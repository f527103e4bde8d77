"""The command line's parsers for sphinx-argparse, with their help texts escaped for reST.

The help texts are written for a terminal (``*.db`` is a glob there, emphasis in reST), so every ``*``
not already part of reST markup is escaped; the parsers themselves are the package's own.
"""

from __future__ import annotations

import argparse
import re

from sb3_pwcq import cli, reproduce, tune

_LONE_STAR = re.compile(r"(?<![\\*])\*(?!\*)")


def _escaped(text: str | None) -> str | None:
    return None if text is None else _LONE_STAR.sub(r"\\*", text)


def _escape(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.description = _escaped(parser.description)
    parser.epilog = _escaped(parser.epilog)
    for action in parser._actions:
        if isinstance(action.help, str):
            action.help = _escaped(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = _escaped(choice.help)
            for subparser in action.choices.values():
                _escape(subparser)
    return parser


def sb3_pwcq_parser() -> argparse.ArgumentParser:
    """``sb3-pwcq``'s parser (train, evaluate, show, export; reproduce and tune have their own)."""
    return _escape(cli.build_parser())


def reproduce_parser() -> argparse.ArgumentParser:
    """``sb3-pwcq reproduce``'s parser."""
    return _escape(reproduce.build_parser())


def tune_parser() -> argparse.ArgumentParser:
    """``sb3-pwcq tune``'s parser."""
    return _escape(tune.build_parser())
