"""What every command does with a mistake in what was typed: one line on stderr, exit status 2."""

from __future__ import annotations

import argparse
import re
from typing import NoReturn


class UsageError(Exception):
    """A mistake in what the user typed: a command prints it as one ``<prog>: error: ...`` line, exit 2."""


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr (no usage block), with exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def one_line(text: object) -> str:
    """``text`` with its line breaks (and the blanks around them) turned into single spaces."""
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()
