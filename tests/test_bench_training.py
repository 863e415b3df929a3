"""bench/training.py on tiny inputs: it measures, prints its peak's derivation and both variants (no timings asserted)."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench" / "training.py"


def _bench(*args, cwd):
    return subprocess.run([sys.executable, str(BENCH), *map(str, args)], capture_output=True, text=True, timeout=600,
                          cwd=cwd, check=False)


def test_the_network_alone_old_and_new(tmp_path):
    proc = _bench("--network-only", "--grid", "8", "8", "8", "--rounds", "1", "--steps", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "FLOP/cycle" in out and "GFLOP/s; measured ceiling (2048^3 matmul)" in out
    rows = [line for line in out.splitlines() if line.startswith(("| 8 |", "| 16 |"))]
    assert len(rows) == 4 and sum("| old | contiguous |" in r for r in rows) == 2
    assert sum("| new | channels_last_3d | 1 |" in r for r in rows) == 2  # experiment=tunnel: one thread


def test_bad_arguments_are_one_line(tmp_path):
    proc = _bench("--data", tmp_path / "none", cwd=tmp_path)
    assert proc.returncode == 1 and proc.stderr.strip().startswith("error: --data")


@pytest.mark.slow
def test_real_epochs_of_both_variants(tmp_path, shard_dir):
    proc = _bench("--data", shard_dir, "--experiment", "smoke", "--epochs", "1", "--rounds", "1", "--steps", "1",
                  cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "round 0 old" in proc.stdout and "round 0 new" in proc.stdout and "goal: epochs >= 3x" in proc.stdout
