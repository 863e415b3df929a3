"""Every bench/ script refuses a bad argument in one line (``error: argument --x: ...``), as the root scripts
refuse a bad config value, before it does any work.

The scripts run in this process (``runpy``, as ``python bench/<script>`` runs them): a refusal is a
``SystemExit`` with one line on stderr; any other exception fails the test with its traceback.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CASES = [
    ("lbm.py", ["--threads", "1", "--xlb-steps", "0"], "error: argument --xlb-steps: must be >= 1, got 0"),
    ("lbm.py", ["--every", "1,0"], "error: argument --every: each must be >= 1, got 0"),
    ("cube.py", ["--average-from", "1.5"], "error: argument --average-from: must be < 1, got 1.5"),
    ("city_tile.py", ["flow.h5", "--z0", "0"], "error: argument --z0: must be > 0 m, got 0"),
    ("geometry.py", ["--repeats", "none"], "error: argument --repeats: must be a number, got none"),
    ("model.py", ["--repeats", "2.5"], "error: argument --repeats: must be a whole number, got 2.5"),
    ("planner.py", ["--obstacle-cost", "nan"], "error: argument --obstacle-cost: must be finite, got nan"),
    ("regret.py", ["--pairs", "0"], "error: argument --pairs: must be >= 1, got 0"),
    ("reproduce.py", ["--trials", "-1"], "error: argument --trials: must be >= 1, got -1"),
    ("flight_study.py", ["--seed", "-3"], "error: argument --seed: must be >= 0, got -3"),
    ("inflow.py", ["--cap", "abc"], "error: argument --cap: must be a number, got abc"),
    ("convergence.py", ["twice", "--target-u", "0"], "error: argument --target-u: must be > 0, got 0"),
    ("training.py", ["--network-only", "--rounds", "0"], "error: argument --rounds: must be >= 1, got 0"),
    ("train_range.py", ["--experiment", "city", "--checkpoint", "x.pt", "--quantile", "1.5"],
     "error: argument --quantile: must be <= 1, got 1.5"),
    ("noise_loss.py", ["--seeds", "0", "1.5"], "error: argument --seeds: must be a whole number, got 1.5"),
]


def test_every_bench_script_is_covered():
    assert {c[0] for c in CASES} == {p.name for p in (REPO / "bench").glob("*.py")}


@pytest.mark.parametrize(("script", "args", "line"), CASES, ids=[f"{c[0]} {' '.join(c[1])}" for c in CASES])
def test_a_bad_argument_is_one_line(tmp_path, monkeypatch, capsys, script, args, line):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(REPO / "bench" / script), *args])
    with pytest.raises(SystemExit) as info:
        runpy.run_path(str(REPO / "bench" / script), run_name="__main__")
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert info.value.code in (1, 2) and len(lines) == 1 and lines[0].startswith(line), out.err[-2000:]
    assert out.out == "" and list(tmp_path.iterdir()) == []  # refused before doing anything
