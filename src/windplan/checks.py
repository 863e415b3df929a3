"""The one check of a number a user gave (a config value, an argument, a file's field), for every stage.

Each stage keeps its own error type (``GeometryError``, ``CfdError``, ``FlightError``, ...) and
passes it in; the rule and the wording are the same everywhere:

* a boolean, ``None`` or anything that is not a number (a numeric string is read as one) is
  ``"<name> must be a number, got <value>"``;
* NaN or infinity is ``"<name> must be finite, got <value>"``;
* a number outside its range is ``"<name> must be >= 0 m/s, got <value>"`` (``>``, ``<=``, ``<``);
* with ``integer=True`` a fraction is ``"<name> must be a whole number, got <value>"``.

:func:`check_number` returns the value as a float (an int with ``integer=True``) so callers
store plain Python numbers; :func:`check_vector` checks a fixed number of them (a point, three gains). :func:`argument` makes the same check an ``argparse`` type, and
:class:`ArgumentParser` refuses a bad command line in one ``error:`` line, as the root scripts do.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from numbers import Real
from typing import Any, NoReturn

import numpy as np


def check_number(value: Any, name: str, *, minimum: float | None = None, maximum: float | None = None,
                 strict: bool = False, strict_maximum: bool = False, integer: bool = False, unit: str = "",
                 error: type[Exception] = ValueError, shown: str | None = None) -> Any:
    """``value`` as a float (an int with ``integer``) if it is a finite number in range, else ``error``.

    Parameters
    ----------
    value
        The number to check: an int, a float, a numpy number or a numeric string.
    name
        What the value is, as the user knows it (``"speed"``, ``"vehicle 'cf' mass_kg"``).
    minimum, maximum
        Bounds, inclusive unless ``strict`` (``> minimum``) or ``strict_maximum`` (``< maximum``).
    integer
        The value must be a whole number; it is returned as an int.
    unit
        Unit written after the bound (``">= 0 m/s"``) and in brackets after "a number" (``[m/s]``).
    error
        The stage's error type, raised with the one-line message.
    shown
        How the value is written in the message (default its ``repr``; the tasks write ``key=value``).
    """
    text = repr(value) if shown is None else shown
    brackets = f" [{unit}]" if unit else ""
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            raise error(f"{name} must be a number{brackets}, got {text}") from None
    elif isinstance(value, Real) and not isinstance(value, bool):
        number = float(value)
    else:
        raise error(f"{name} must be a number{brackets}, got {text}")
    if not math.isfinite(number):
        raise error(f"{name} must be finite{brackets}, got {text}")
    if integer and not number.is_integer():
        raise error(f"{name} must be a whole number{brackets}, got {text}")
    after = f" {unit}" if unit else ""
    if minimum is not None and (number <= minimum if strict else number < minimum):
        raise error(f"{name} must be {'>' if strict else '>='} {minimum}{after}, got {text}")
    if maximum is not None and (number >= maximum if strict_maximum else number > maximum):
        raise error(f"{name} must be {'<' if strict_maximum else '<='} {maximum}{after}, got {text}")
    return int(number) if integer else number


def argument(*, minimum: float | None = None, maximum: float | None = None, strict: bool = False,
             strict_maximum: bool = False, integer: bool = False, unit: str = "") -> Callable[[str], Any]:
    """An ``argparse`` ``type=`` that applies :func:`check_number` (argparse names the option in its message)."""

    def parse(text: str) -> Any:
        try:
            return check_number(text, "the value", minimum=minimum, maximum=maximum, strict=strict,
                                strict_maximum=strict_maximum, integer=integer, unit=unit, shown=text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("the value ")) from None

    parse.__name__ = "whole number" if integer else "number"
    return parse


class ArgumentParser(argparse.ArgumentParser):
    """``argparse`` that refuses a bad command line with one line, ``error: <what>``, and exit code 2.

    ``--help`` still prints the whole usage; only the refusal is one line (no usage block above it).
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message}\n")


_COUNT_WORDS = {2: "two", 3: "three", 4: "four"}


def check_vector(value: Any, name: str, *, length: int = 3, minimum: float | None = None, strict: bool = False,
                 broadcast: bool = False, unit: str = "", error: type[Exception] = ValueError) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` finite floats (each >= or > ``minimum``), else ``error``.

    With ``broadcast`` a single number stands for all ``length`` of them (a gain for x, y and z).
    The message is ``"<name> must be three finite numbers > 0 [m], got <value>"``.
    """
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = np.full(0, np.nan)
    if broadcast and v.ndim == 0:
        v = np.full(length, float(v))
    ok = v.shape == (length,) and bool(np.all(np.isfinite(v)))
    if ok and minimum is not None:
        ok = bool(np.all(v > minimum) if strict else np.all(v >= minimum))
    if not ok:
        bound = "" if minimum is None else f" {'>' if strict else '>='} {minimum}"
        count = _COUNT_WORDS.get(length, str(length))
        either = f"a finite number{bound} or {count} of them" if broadcast else f"{count} finite numbers{bound}"
        raise error(f"{name} must be {either}{f' [{unit}]' if unit else ''}, got {value!r}")
    return tuple(float(x) for x in v)
