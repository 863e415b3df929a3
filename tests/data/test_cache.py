"""The in-memory cache of the training split, and the sampling errors the data module serves."""

import logging

import numpy as np
import pytest
import torch

from windplan.data import DataError
from windplan.data import cache as cache_module
from windplan.data.cache import decide_cache, sample_bytes
from windplan.data.datamodule import ShardDataModule
from windplan.data.dataset import read_model_frame_sample
from windplan.geometry import Scene
from windplan.geometry.rotation import flow_angle_deg, to_model_frame


def _items(dm, split):
    torch.manual_seed(0)
    ds = dm.dataset(split)
    return [ds[i] for i in range(len(ds))]


@pytest.mark.parametrize("which", ["noisy_shard_dir", "v1_shard_dir"])
def test_cached_items_equal_streamed_ones_for_both_schemas(which, request):
    directory = request.getfixturevalue(which)
    stderr = which == "noisy_shard_dir"
    kw = {"multiple": 8, "val": 2 / 12, "test": 2 / 12, "batch_size": 2, "stderr": stderr}
    cached = ShardDataModule(directory, cache="memory", **kw)
    cached.setup("fit")
    streamed = ShardDataModule(directory, cache="none", **kw)
    streamed.setup("fit")
    assert cached.dataset("train").cached and not streamed.dataset("train").cached
    assert cached.stats == streamed.stats
    for split in ("train", "val"):  # train items are mirrored at random: the same draws either way
        for a, b in zip(_items(cached, split), _items(streamed, split), strict=True):
            assert a.keys() == b.keys() and ("stderr" in a) == stderr
            for key in a:
                if isinstance(a[key], torch.Tensor):
                    torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
                else:
                    assert a[key] == b[key]
    # The cache is read once: no shard handle stays open, and batches come without touching the files.
    assert cached.dataset("train")._handles._files == {}
    batch = next(iter(cached.train_dataloader()))
    assert batch["sdf"].shape == (2, 1, 16, 16, 8)


def test_a_cache_larger_than_memory_is_refused_in_one_line_or_streamed(shard_dir, monkeypatch, caplog):
    need = 10 * sample_bytes((16, 16, 8), stderr=False)
    monkeypatch.setattr(cache_module, "available_memory", lambda: need // 4)
    dm = ShardDataModule(shard_dir, multiple=8, val=2 / 12, test=2 / 12, cache="memory")
    with pytest.raises(DataError) as err:
        dm.setup("fit")
    message = str(err.value)
    assert "\n" not in message and "(10 samples)" in message and "cache=none" in message
    assert f"needs {need / 2**20:.1f} MiB but only {need / 4 / 2**20:.1f} MiB of memory is available" in message
    with caplog.at_level(logging.INFO, logger="windplan.data.cache"):
        dm = ShardDataModule(shard_dir, multiple=8, val=2 / 12, test=2 / 12, cache="auto")
        dm.setup("fit")
    assert not dm.dataset("train").cached and "streaming from the shards" in caplog.text
    assert len(list(dm.train_dataloader())) == 8  # it still trains, from the shards
    with pytest.raises(DataError, match="unknown cache mode 'ram'"):
        decide_cache("ram", 1, "x")


def test_noise_aware_data_refuses_schema_1_samples_in_one_line(v1_shard_dir):
    dm = ShardDataModule(v1_shard_dir, multiple=8, val=2 / 12, test=2 / 12, stderr=True)
    with pytest.raises(DataError) as err:
        dm.setup("fit")
    message = str(err.value)
    assert "\n" not in message and "8 of 8 samples have none (schema v1" in message and "model.noise=none" in message
    # Without sampling errors asked for, the same data trains as it always did.
    dm = ShardDataModule(v1_shard_dir, multiple=8, val=2 / 12, test=2 / 12)
    dm.setup("fit")
    assert "stderr" not in dm.dataset("train")[0]


def test_standard_errors_turn_into_the_model_frame_with_the_wind(noisy_shard_dir):
    dm = ShardDataModule(noisy_shard_dir, multiple=8, val=0, test=0, stderr=True, augment=False)
    dm.prepare_split()
    ref = next(r for r in dm.refs if r.wind_from_deg == 180.0)  # the model frame is the world turned by 90 deg
    sample = read_model_frame_sample(ref, stderr=True)
    from windplan.cfd.shards import iter_samples

    world = next(s for s in iter_samples(ref.shard) if s.sample_id == ref.sample_id)
    scene = to_model_frame(Scene(world.occupancy, dx=ref.dx), 180.0)
    assert flow_angle_deg(180.0) == 90.0 and scene.rotation_deg == 90.0
    # A quarter turn moves cells without interpolation and swaps the horizontal components: the model's
    # along-wind error is the world's y error, its cross-wind error the world's x error.
    expected = np.stack([np.rot90(world.stderr[c], k=-1, axes=(0, 1)) for c in (1, 0, 2, 3)])
    expected[:, scene.occupancy] = 0.0
    np.testing.assert_allclose(sample.stderr, expected, rtol=1e-5, atol=1e-6)
    assert (sample.stderr[:, scene.occupancy] == 0).all() and sample.stderr[:, sample.fluid].min() > 0
