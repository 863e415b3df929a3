"""The root scripts refuse a bad request with one line on stderr, exit code 1, and no run directory left."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

CASES = [
    ("plan.py", ["speed=fast"], "error: speed must be a number [m/s], got speed=fast"),
    ("simulate.py", ["speed=-1", "cfd.engine.options.threads=1"],
     "error: inflow speed must be >= 0 m/s (set the direction with wind_from_deg), got -1"),
    ("fly.py", ["backend=warp"], "error: In 'fly': Could not find 'backend/warp'; the options are cflib, none, sim"),
    ("fly.py", ["backend=null"], "error: backend=null: a config group needs one of its options, not null"),
    ("scene.py", ["scenario=mesh", "scenario.dx=0.1"], "error: scenario.file is not set (??? in the config): give scenario.file=<value>"),
    ("train.py", ["mode=bogus", "logger=csv"], "error: mode must be train or eval, got mode=bogus"),
]


@pytest.mark.parametrize(("script", "overrides", "line"), CASES, ids=[f"{c[0]} {' '.join(c[1])}" for c in CASES])
def test_a_refused_request_is_one_line_and_leaves_no_run_directory(tmp_path, script, overrides, line):
    run_dir = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PYTHONWARNINGS="ignore")
    env.pop("HYDRA_FULL_ERROR", None)
    proc = subprocess.run([sys.executable, str(REPO / script), *overrides, f"hydra.run.dir={run_dir}"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == line, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout and "HYDRA_FULL_ERROR" not in proc.stderr
    assert not run_dir.exists() and list(tmp_path.iterdir()) == []
