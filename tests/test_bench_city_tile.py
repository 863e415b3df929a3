"""bench/city_tile.py on tiny real inputs: the 4 m test checkpoint against synthetic 4 m shards."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench" / "city_tile.py"


def _bench(*args, cwd):
    return subprocess.run([sys.executable, str(BENCH), *map(str, args)], capture_output=True, text=True, timeout=300,
                          cwd=cwd, check=False)


def test_city_tile_bench_scores_every_sample(tmp_path, shard_dir, trained_checkpoint):
    out = tmp_path / "rows.json"
    proc = _bench("--checkpoint", trained_checkpoint, shard_dir, "--json", out, "--threads", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads(out.read_text())
    assert len(rows) == 12 and "**mean of 12**" in proc.stdout
    for row in rows:
        assert set(row["surrogate"]) == {"nl2", "nl2_u", "nl2_v", "nl2_w", "nl2_k"}
        assert all(np.isfinite(v) and v > 0 for v in row["surrogate"].values())
        # The inflow baseline has w = 0 everywhere: its w error is exactly the whole of the CFD's w.
        assert row["inflow"]["nl2_w"] == 1.0
    # Along the wind, the per-channel errors do not depend on which way the wind blows on the map.
    by_dir = {d: np.mean([r["inflow"]["nl2_u"] for r in rows if r["wind_from_deg"] == d]) for d in (180.0, 270.0)}
    assert abs(by_dir[180.0] - by_dir[270.0]) < 0.15


def test_city_tile_bench_refuses_a_checkpoint_at_another_spacing(tmp_path, shard_dir, trained_checkpoint):
    from windplan.model import Surrogate, load_surrogate

    city = load_surrogate(trained_checkpoint)
    tunnel = Surrogate(city.net, city.stats, dx=0.125).save(tmp_path / "tunnel.pt")  # a wind-tunnel spacing
    proc = _bench("--checkpoint", tunnel, shard_dir, cwd=tmp_path)
    assert proc.returncode == 1 and "the flow is at 4.0 m cells" in proc.stderr.strip().splitlines()[-1]
    proc = _bench("--checkpoint", tmp_path / "none.pt", shard_dir, cwd=tmp_path)
    assert proc.returncode == 1 and "no checkpoint at" in proc.stderr


def test_city_tile_bench_scores_both_ways_of_inference_beside_the_noise_floor(tmp_path, noisy_shard_dir,
                                                                              trained_checkpoint):
    out = tmp_path / "rows.json"
    proc = _bench("--checkpoint", trained_checkpoint, noisy_shard_dir, "--json", out, "--threads", "1",
                  "--inference", "whole", "windows", "--level", "6", "--upstream", "8", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads(out.read_text())
    assert len(rows) == 24 and {r["inference"] for r in rows} == {"whole", "windows"}
    for row in rows:
        floor = row["noise_floor"]
        assert floor is not None and 0.02 < floor["nl2_u"] < 0.2  # the shards' sampling errors, 0.2 sqrt(2k/3)
        o = row["open"]
        assert o["n_open"] > 0 and np.isfinite(o["surrogate_u_open"]) and np.isfinite(o["cfd_u_open"])
        assert o["level_m"] == 6.0 and row["cfd_steps"] == 0
    assert "whole: overall" in proc.stdout and "windows: overall" in proc.stdout


@pytest.mark.slow
def test_model_bench_judges_the_city_model_against_a_cfd_file(tmp_path, noisy_shard_dir, trained_checkpoint):
    from windplan.cfd.shards import list_shards

    shard = list_shards(noisy_shard_dir)[0]
    proc = subprocess.run([sys.executable, str(REPO / "bench" / "model.py"), "--only-city", "--city-cfd", str(shard),
                           "--city-checkpoint", str(trained_checkpoint), "--cfd-steps", "5", "--repeats", "1",
                           "--threads", "1"], capture_output=True, text=True, timeout=600, cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"against {shard}: nl2" in proc.stdout and "the file's noise floor" in proc.stdout
    assert "goal: surrogate >= 1000x faster than that CFD" in proc.stdout
