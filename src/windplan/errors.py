"""The base of every error a user can act on, and the plain wording of numbers in messages and titles.

Each stage raises its own error (``GeometryError``, ``CfdError``, ``PlanningError``, ...), all
subclasses of :class:`WindplanError`: bad input, a bad config value, a missing optional
extra, hardware that is not there. The root scripts print such an error as one line
(``error: <message>``) without a traceback; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable
from numbers import Integral, Real
from typing import Any

import numpy as np


class WindplanError(Exception):
    """An error in what was asked (input, config, environment), explained by its message alone."""


def plain(value: Any, digits: int = 6) -> str:
    """``value`` written as a person would: ``(10, 1.5, 0.8)``, not ``(np.float64(10.0), ...)``.

    Numbers get up to ``digits`` significant digits, sequences and arrays parentheses;
    anything else its ``str``.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, Integral):
        return str(int(value))
    if isinstance(value, Real):
        number = float(value)
        return f"{number:.{digits}g}" if math.isfinite(number) else str(number)
    if isinstance(value, (tuple, list)) or (isinstance(value, Iterable) and not isinstance(value, (str, bytes, dict))):
        return "(" + ", ".join(plain(v, digits) for v in value) + ")"
    return str(value)


def plural(n: int, noun: str, nouns: str | None = None) -> str:
    """``"1 trial"``, ``"3 trials"``: a count with its noun in the right number (``nouns`` if not ``noun + "s"``)."""
    return f"{n} {noun if n == 1 else (nouns or noun + 's')}"


def exit_code(call: Callable[[], Any]) -> int:
    """Run ``call``; 0 when it returns, 1 with a :class:`WindplanError` said in one ``error:`` line on stderr.

    What ``bench/`` scripts return from ``main``: the user's mistake is one line, as the root scripts
    say it; any other exception is a bug and keeps its traceback.
    """
    try:
        call()
    except WindplanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0
