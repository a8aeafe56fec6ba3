"""Command-line plumbing shared by every command of both packages: bad input ends in one line and exit status 2.

``CommandParser`` is an ``argparse.ArgumentParser`` whose errors are one line naming the closest valid option;
``bounded_int`` builds ``type=`` callables for integer options with a range; ``refuse`` reports an error a command
raised on purpose for bad input as that same one line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

from sim_env.errors import closest_names

BAD_INPUT = 2  # argparse's status for a bad command line; every command uses it for any refused input


class CommandParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``prog: message (see prog --help)``), exit status 2."""

    def error(self, message: str) -> NoReturn:
        prefix = "unrecognized arguments: "
        if message.startswith(prefix):
            options = [s for action in self._actions for s in action.option_strings]
            hints = [f"{arg!r} (did you mean {' or '.join(close)}?)" if (close := closest_names(arg, options))
                     else repr(arg) for arg in message[len(prefix):].split()]  # fmt: skip
            message = prefix + ", ".join(hints)
        self.exit(BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def bounded_int(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` accepting integers in ``[minimum, maximum]`` (either end open when None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            low = "" if minimum is None else f"{minimum} <= "
            high = "" if maximum is None else f" <= {maximum}"
            raise argparse.ArgumentTypeError(f"{value} is out of range (valid: {low}value{high})")
        return value

    parse.__name__ = "integer"  # argparse names the type in its message
    return parse


def refuse(prog: str, error: BaseException | str) -> int:
    """Print ``prog: message`` (on one line) on stderr and return the bad-input status, for ``return refuse(...)``."""
    print(f"{prog}: {' '.join(str(error).split())}", file=sys.stderr)
    return BAD_INPUT
