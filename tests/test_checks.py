"""windplan.checks: the one number check every stage uses, its wording, and the one-line argparse refusal."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from windplan.checks import ArgumentParser, argument, check_number, check_vector

SRC = Path(__file__).resolve().parents[1] / "src" / "windplan"


class StageError(ValueError):
    pass


@pytest.mark.parametrize(("value", "kw", "message"), [
    ("fast", {}, "speed must be a number, got 'fast'"),
    (True, {}, "speed must be a number, got True"),
    (None, {}, "speed must be a number, got None"),
    (float("nan"), {"unit": "m/s"}, r"speed must be finite \[m/s\], got nan"),
    (-1, {"minimum": 0, "unit": "m/s"}, "speed must be >= 0 m/s, got -1"),
    (0.0, {"minimum": 0, "strict": True}, "speed must be > 0, got 0.0"),
    (5, {"maximum": 4}, "speed must be <= 4, got 5"),
    (1.5, {"integer": True}, "speed must be a whole number, got 1.5"),
])
def test_a_bad_number_is_one_line_in_the_stage_error(value, kw, message):
    with pytest.raises(StageError, match=f"^{message}$"):
        check_number(value, "speed", error=StageError, **kw)


def test_a_good_number_comes_back_as_a_plain_float_or_int():
    assert check_number(np.float32(0.5), "x") == 0.5 and type(check_number(np.float32(0.5), "x")) is float
    assert check_number("2", "x", integer=True, minimum=1) == 2 and type(check_number(2.0, "x", integer=True)) is int
    assert check_number(0, "x", minimum=0) == 0.0
    assert check_number(1, "x", shown="x=1") == 1.0
    with pytest.raises(ValueError, match="got x=-1"):
        check_number(-1, "x", minimum=0, shown="x=-1")


def test_a_vector_has_its_length_finite_entries_and_bound():
    assert check_vector([1, 2, 3], "origin") == (1.0, 2.0, 3.0)
    assert check_vector(4.0, "ki", broadcast=True, minimum=0, strict=True) == (4.0, 4.0, 4.0)
    with pytest.raises(StageError, match=r"^origin must be three finite numbers \[m\], got \(0.0, 0.0\)$"):
        check_vector((0.0, 0.0), "origin", unit="m", error=StageError)
    with pytest.raises(ValueError, match="origin must be three finite numbers"):
        check_vector((0.0, np.inf, 0.0), "origin")
    with pytest.raises(ValueError, match=r"ki must be a finite number > 0 or three of them, got \[4, 0, 8\]"):
        check_vector([4, 0, 8], "ki", minimum=0, strict=True, broadcast=True)
    with pytest.raises(ValueError, match="must be two finite numbers"):
        check_vector("ab", "pair", length=2)


def test_an_argparse_refusal_is_one_line_naming_the_option(capsys):
    parser = ArgumentParser()
    parser.add_argument("--steps", type=argument(minimum=1, integer=True), default=20)
    assert parser.parse_args(["--steps", "3"]).steps == 3
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["--steps", "0"])
    assert info.value.code == 2
    assert capsys.readouterr().err == "error: argument --steps: must be >= 1, got 0\n"
    with pytest.raises(SystemExit):
        parser.parse_args(["--steps", "many"])
    assert capsys.readouterr().err == "error: argument --steps: must be a number, got many\n"


def _hand_written_finite_checks() -> list[str]:
    """Functions outside windplan.checks that test a scalar with ``math.isfinite`` and raise about it."""
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if path.name == "checks.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.FunctionDef):
                continue
            text = ast.unparse(node)
            if "math.isfinite(" in text and "must be" in text and "raise" in text:
                found.append(f"{path.relative_to(SRC)}:{node.name}")
    return found


# Still hand-written, each for a reason: the CFD stage's shard schema, being changed apart, and the model stage's
# inference, another engineer's work.
ALLOWED = {"cfd/shards.py", "model/inference.py"}


def test_no_stage_writes_its_own_finite_number_check():
    assert [f for f in _hand_written_finite_checks() if f.split(":")[0] not in ALLOWED] == []
