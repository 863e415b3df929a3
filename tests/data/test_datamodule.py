import logging
import pickle
import shutil

import h5py
import numpy as np
import pytest
import torch

from windplan.cfd.shards import ShardError, list_shards
from windplan.data import DataError, NormStats, compute_stats, fit_grid, mirror_y, padded_shape, split_by_geometry
from windplan.data.datamodule import ShardDataModule
from windplan.data.dataset import read_model_frame
from windplan.data.splits import geometries_of
from windplan.geometry import Scene
from windplan.geometry.rotation import fields_to_model, fields_to_world, to_model_frame


def test_geometry_split_has_no_leakage_and_is_deterministic():
    ids = [f"g{g}" for g in range(20) for _ in range(5)]
    a = split_by_geometry(ids, val=0.2, test=0.1, seed=3)
    assert a == split_by_geometry(ids, val=0.2, test=0.1, seed=3)
    assert a != split_by_geometry(ids, val=0.2, test=0.1, seed=4)
    geoms = geometries_of(ids, a)
    assert not (geoms["train"] & geoms["val"]) and not (geoms["train"] & geoms["test"]) and not (geoms["val"] & geoms["test"])
    assert sorted(i for part in a.values() for i in part) == list(range(100))
    assert (len(a["val"]), len(a["test"])) == (20, 10)


def test_paper_counts_are_met_to_within_one_geometry():
    rng = np.random.default_rng(0)
    ids = [f"city{g}" for g in range(73) for _ in range(int(rng.integers(40, 53)))]
    split = split_by_geometry(ids, val=256, test=64, seed=0)
    assert abs(len(split["val"]) - 256) <= 26 and abs(len(split["test"]) - 64) <= 26
    assert len(split["train"]) == len(ids) - len(split["val"]) - len(split["test"])


def test_empty_splits_are_refused_clearly():
    with pytest.raises(DataError, match="split 'val' is empty"):
        split_by_geometry(["only"] * 4, val=0.25, test=0)
    with pytest.raises(DataError, match="split 'val' is empty: 2 geometries"):
        split_by_geometry(["a", "b"], val=0.5, test=0.5)


def test_datamodule_serves_padded_model_frame_batches(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=16, val=2 / 12, test=2 / 12, batch_size=2)
    dm.setup("fit")
    assert dm.grid == (16, 16, 16) and dm.dx == 4.0
    geoms = {name: {r.geometry_id for r in refs} for name, refs in dm.split.items()}
    assert not (geoms["train"] & (geoms["val"] | geoms["test"])) and len(dm.split["train"]) == 8
    batch = next(iter(dm.val_dataloader()))
    assert batch["sdf"].shape == (2, 1, 16, 16, 16) and batch["fields"].shape == (2, 4, 16, 16, 16)
    assert batch["fluid"].shape == (2, 1, 16, 16, 16) and batch["speed"].shape == (2,)
    # Padding (z >= 8): SDF far, targets and mask 0.
    assert (batch["fluid"][..., 8:] == 0).all() and (batch["fields"][..., 8:] == 0).all()
    far = batch["sdf"][..., :8].amax(dim=(1, 2, 3, 4))
    assert torch.equal(batch["sdf"][..., 8:].amin(dim=(1, 2, 3, 4)), far)
    # Solid cells are masked and hold no flow.
    solid = batch["sdf"][..., :8] < 0
    assert solid.any() and (batch["fluid"][..., :8][solid] == 0).all()


def test_statistics_come_from_the_training_split_only(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=8, val=2 / 12, test=2 / 12)
    dm.setup("fit")
    expected = compute_stats(((*read_model_frame(r), r.speed) for r in dm.split["train"]), dx=4.0, grid=dm.grid)
    assert dm.stats == expected and dm.stats.n_samples == 8
    everything = compute_stats(((*read_model_frame(r), r.speed) for r in dm.refs), dx=4.0)
    assert not np.allclose(everything.mean, expected.mean)
    assert NormStats.from_dict(dm.stats.as_dict()) == dm.stats


def test_mirror_is_exact(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=8)
    dm.prepare_split()
    sdf, fields, fluid = read_model_frame(dm.refs[0])
    m_sdf, m_fields, m_fluid = mirror_y(sdf, fields, fluid)
    np.testing.assert_array_equal(m_fields[1], -fields[1][:, ::-1])
    for c in (0, 2, 3):
        np.testing.assert_array_equal(m_fields[c], fields[c][:, ::-1])
    back = mirror_y(m_sdf, m_fields, m_fluid)
    for a, b in zip(back, (sdf, fields, fluid)):
        np.testing.assert_array_equal(a, b)


def test_world_to_model_frame_inverts_the_cfd_stage_rotation():
    rng = np.random.default_rng(1)
    occ = np.zeros((12, 12, 4), dtype=bool)
    occ[3:6, 7:9, :2] = True
    world = Scene(occ, dx=4.0)
    model = to_model_frame(world, 180.0)
    model_fields = rng.normal(size=(4, 12, 12, 4)).astype(np.float32)
    np.testing.assert_allclose(fields_to_model(fields_to_world(model_fields, model), world, 180.0), model_fields,
                               atol=1e-5)


def test_fit_grid_crops_keeping_inlet_ground_and_centre():
    a = np.arange(1 * 10 * 12 * 6, dtype=np.float32).reshape(1, 10, 12, 6)
    out = fit_grid(a, (8, 8, 8), fill=-1.0)
    np.testing.assert_array_equal(out[:, :, :, :6], a[:, :8, 2:10, :])
    assert (out[..., 6:] == -1).all()
    assert padded_shape((10, 12, 6), 4) == (12, 12, 8)
    with pytest.raises(DataError, match="multiples of 4"):
        padded_shape((10, 12, 6), 4, target=(8, 8, 6))


def _copy(shard_dir, tmp_path):
    for p in list_shards(shard_dir):
        shutil.copy(p, tmp_path / p.name)
    return list_shards(tmp_path)


def test_bad_shards_are_skipped_named_and_the_rest_still_load(shard_dir, tmp_path, caplog):
    shards = _copy(shard_dir, tmp_path)
    with h5py.File(shards[0], "a") as f:
        del f["samples/g000-s00/k"]
    with h5py.File(shards[1], "a") as f:
        f["samples/g001-s01/u"][0, 0, 0] = np.nan
    (tmp_path / "zz-truncated.h5").write_bytes(shards[2].read_bytes()[:500])
    with h5py.File(shards[3], "a") as f:  # the header check the CFD stage's reader makes, too
        f.attrs["schema_version"] = 3
    with caplog.at_level(logging.WARNING):
        dm = ShardDataModule(tmp_path, multiple=8)
        dm.prepare_split()
    assert len(dm.refs) == 12 - 2 - 2 and len(dm.skipped) == 4
    text = caplog.text
    assert f"{shards[3].name} has schema version 3; this windplan reads versions [1, 2]" in text
    assert "'g000-s00'" in text and shards[0].name in text and "missing arrays ['k']" in text
    assert "'g001-s01'" in text and shards[1].name in text and "u holds 1 NaN" in text
    assert "zz-truncated.h5" in text


def test_nan_without_the_finite_check_is_named_when_read(shard_dir, tmp_path):
    shards = _copy(shard_dir, tmp_path)
    with h5py.File(shards[0], "a") as f:
        f["samples/g000-s01/w"][1, 1, 1] = np.inf
    dm = ShardDataModule(tmp_path, multiple=8, val=0, test=0, check_finite=False, augment=False)
    dm.prepare_split()
    ds = dm.dataset("train")
    idx = next(i for i, r in enumerate(ds.refs) if r.sample_id == "g000-s01")
    with pytest.raises(ShardError, match=f"'g000-s01' in .*{shards[0].name}: w holds 1 NaN/Inf"):
        ds[idx]


def test_empty_directory_and_empty_split_are_clear_errors(shard_dir, tmp_path):
    with pytest.raises(DataError, match="no usable samples"):
        ShardDataModule(tmp_path, multiple=8).prepare_split()
    dm = ShardDataModule(shard_dir, multiple=8, test=0)
    with pytest.raises(DataError, match="split 'test' is empty"):
        dm.test_dataloader()


def test_dataset_pickles_without_open_handles_and_loads_in_workers(shard_dir):
    dm = ShardDataModule(shard_dir, multiple=8, num_workers=2, batch_size=2)
    dm.setup("fit")
    ds = dm.dataset("train")
    ds[0]  # opens a handle in this process
    clone = pickle.loads(pickle.dumps(ds))
    assert clone._handles._files == {}
    labels = [lbl for batch in dm.train_dataloader() for lbl in batch["label"]]
    assert sorted(labels) == sorted(r.label for r in dm.split["train"])


def test_a_directory_mixing_spacings_needs_a_choice(tmp_path):
    from windplan.data.dataset import DataError, index_shards
    from windplan.data.synthetic import write_synthetic_dataset

    for dx in (4.0, 0.125):
        for shard in write_synthetic_dataset(tmp_path / f"dx{dx}", n_geometries=2, speeds=(3.0,), grid=(16, 16, 8), dx=dx):
            shard.rename(tmp_path / f"{dx}-{shard.name}")
    with pytest.raises(DataError, match=r"mix grid spacings \[0.125, 4.0\].*data.dx"):
        index_shards(tmp_path)
    refs, _ = index_shards(tmp_path, dx=0.125)
    assert len(refs) == 2 and {r.dx for r in refs} == {0.125}
    dm = ShardDataModule(tmp_path, dx=4.0, val=0, test=0, augment=False)
    dm.prepare_split()
    assert dm.dx == 4.0 and len(dm.refs) == 2


def test_statistics_are_of_speed_scaled_targets():
    from windplan.data.stats import SPEED_FLOOR, speed_scale_factors

    rng = np.random.default_rng(0)
    shape = rng.normal(1.0, 0.3, size=(4, 6, 5, 4))
    shape[3] = np.abs(shape[3])
    fluid = np.ones((6, 5, 4), dtype=bool)
    sdf = np.ones((6, 5, 4), dtype=np.float32)
    samples = []
    for speed in (2.0, 5.0):
        fields = shape * speed_scale_factors([speed])[0][:, None, None, None]
        samples.append((sdf, fields.astype(np.float32), fluid, speed))
    stats = compute_stats(samples, dx=1.0)
    # Flow that scales with the incident speed has the statistics of its shape alone.
    np.testing.assert_allclose(stats.mean, shape.reshape(4, -1).mean(axis=1), rtol=1e-5)
    np.testing.assert_allclose(stats.std, shape.reshape(4, -1).std(axis=1), rtol=1e-4)
    assert speed_scale_factors([0.0])[0].tolist() == [SPEED_FLOOR] * 3 + [SPEED_FLOOR**2]


def test_heldout_families_and_geometries_never_reach_training():
    from windplan.data.splits import heldout_geometries

    ids = [f"{fam}-tunnel-s{k}" for fam in ("blocks", "towers", "courtyards", "staggered") for k in range(10)
           for _ in range(2)]
    families = [gid.split("-")[0] for gid in ids]
    held = heldout_geometries(ids, ["courtyards"], families_of=families, patterns=["staggered-tunnel-s[0-4]"])
    assert held == {f"courtyards-tunnel-s{k}" for k in range(10)} | {f"staggered-tunnel-s{k}" for k in range(5)}
    split = split_by_geometry(ids, val=0.1, test=0.1, seed=0, heldout=held)
    geoms = geometries_of(ids, split)
    assert geoms["heldout"] == held and not held & (geoms["train"] | geoms["val"] | geoms["test"])
    assert sorted(i for part in split.values() for i in part) == list(range(len(ids)))
    # val and test sizes are fractions of what is not held out (50 samples -> about 5 each)
    assert abs(len(split["val"]) - 5) <= 1
    assert abs(len(split["test"]) - 5) <= 1
    assert split_by_geometry(ids, val=0.1, test=0.1, seed=0)["heldout"] == []


def test_the_datamodule_holds_out_families_and_names_unknown_ones(tmp_path):
    from windplan.data.synthetic import write_synthetic_dataset

    write_synthetic_dataset(tmp_path, n_geometries=6, speeds=(3.0,), grid=(16, 16, 8), dx=4.0)
    dm = ShardDataModule(tmp_path, val=0, test=0, heldout_geometries=["*1", "*2"], augment=False)
    dm.prepare_split()
    assert {r.family for r in dm.refs} == {"synthetic"}
    assert len(dm.split["heldout"]) == 2 and {r.geometry_id[-1] for r in dm.split["heldout"]} == {"1", "2"}
    assert len(dm.split["train"]) == 4 and len(dm.dataset("heldout")) == 2
    everything = ShardDataModule(tmp_path, val=0, test=0, heldout_families=["synthetic", "courtyards"])
    with pytest.raises(DataError, match="split 'train' is empty"):
        everything.prepare_split()
    with pytest.raises(DataError, match=r"held-out families \['domes'\] are neither procedural families"):
        ShardDataModule(tmp_path, val=0, test=0, heldout_families=["domes"]).prepare_split()


@pytest.mark.parametrize("k_transform", ["linear", "sqrt"])
def test_targets_round_trip_through_the_k_transform(k_transform):
    from windplan.data.stats import fields_to_targets, targets_to_fields

    rng = np.random.default_rng(1)
    shape = rng.normal(1.0, 0.3, size=(4, 6, 5, 4))
    shape[3] = np.abs(shape[3]) * 0.05
    fluid = np.ones((6, 5, 4), dtype=bool)
    sdf = np.ones((6, 5, 4), dtype=np.float32)
    samples = [(sdf, (shape * np.array([u, u, u, u * u])[:, None, None, None]).astype(np.float32), fluid, u)
               for u in (2.0, 5.0)]
    stats = compute_stats(samples, dx=1.0, k_transform=k_transform)
    assert stats.k_transform == k_transform and NormStats.from_dict(stats.as_dict()) == stats
    fields = torch.from_numpy(np.stack([s[1] for s in samples]))
    speed = torch.tensor([2.0, 5.0])
    targets = fields_to_targets(fields, speed, stats)
    # standardised over the training samples: mean 0, std 1 per channel
    np.testing.assert_allclose(targets.mean(dim=(0, 2, 3, 4)).numpy(), 0.0, atol=1e-5)
    np.testing.assert_allclose(targets.std(dim=(0, 2, 3, 4), unbiased=False).numpy(), 1.0, atol=1e-4)
    np.testing.assert_allclose(targets_to_fields(targets, speed, stats).numpy(), fields.numpy(), rtol=1e-5, atol=1e-7)
    if k_transform == "sqrt":  # k is the square of a velocity scale: never negative, whatever the network says
        assert float(targets_to_fields(torch.full_like(targets, -50.0), speed, stats)[:, 3].min()) >= 0.0
    with pytest.raises(DataError, match="unknown k transform 'log'"):
        compute_stats(samples, dx=1.0, k_transform="log")
