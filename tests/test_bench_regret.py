"""bench/regret.py on tiny real inputs: the shipped scenario 1 CFD sample, relabelled into procedural families."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from windplan.cfd.shards import exact_error_attrs, iter_samples, sample_attrs, write_shard

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench" / "regret.py"
SHIPPED = REPO / "data" / "models" / "surrogate_tunnel.pt"


def _bench(*args, cwd):
    return subprocess.run([sys.executable, str(BENCH), *map(str, args)], capture_output=True, text=True, timeout=300,
                          cwd=cwd, check=False)


@pytest.fixture()
def tunnel_dataset(tmp_path):
    """Six 0.125 m samples, one geometry each: two of every family in (towers, courtyards, staggered)."""
    (cfd,) = iter_samples(REPO / "data" / "flows" / "scenario1.h5")
    out = tmp_path / "dataset"
    out.mkdir()
    for family in ("towers", "courtyards", "staggered"):
        samples = []
        for seed in (0, 1):
            gid = f"{family}-tunnel-s{seed}"
            # A version-1 flow (no sampling errors) is rewritten as a version-2 sample known exactly.
            attrs = {**exact_error_attrs(), **cfd.attrs, "geometry_id": gid,
                     "geometry_source": {"kind": "procedural", "family": family}}
            stderr = cfd.stderr if cfd.stderr is not None else np.zeros_like(cfd.fields)
            samples.append(replace(cfd, sample_id=f"{gid}-000", attrs=sample_attrs(**attrs), stderr=stderr))
        write_shard(out / f"shard-{family}.h5", samples)
    return out


@pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped surrogate in data/models")
def test_regret_bench_plans_held_out_samples_and_judges_them_on_cfd(tmp_path, tunnel_dataset):
    out = tmp_path / "regret.json"
    proc = _bench("--dataset", tunnel_dataset, "--samples", 3, "--pairs", 1, "--json", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(out.read_text())
    # Only the held-out families of conf/experiment/tunnel.yaml, taken in turn.
    assert [s["family"] for s in doc["samples"]] == ["courtyards", "staggered", "courtyards"]
    assert doc["summary"]["pairs"] == 3 and len(doc["pairs"]) == 3
    for row in doc["pairs"]:
        assert abs(row["regret_cfd"]) < 1e-9  # the CFD plan is the CFD optimum
        assert row["regret_surrogate"] >= -1e-9 and row["regret_naive"] >= -1e-9
    assert 0.0 <= doc["summary"]["surrogate_cheaper_than_naive"] <= 1.0
    assert "median regret" in proc.stdout


def test_regret_bench_says_in_one_line_that_the_dataset_is_missing(tmp_path):
    proc = _bench("--dataset", tmp_path / "none", cwd=tmp_path)
    assert proc.returncode == 1
    assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("error: no dataset at")
