import errno

import h5py
import numpy as np
import pytest

from windplan.cfd import shards
from windplan.cfd.shards import Sample, ShardError, iter_samples, list_shards, sample_attrs, sample_ids, write_shard


def make_sample(sample_id: str = "s0", seed: int = 0, grid=(8, 6, 4)) -> Sample:
    rng = np.random.default_rng(seed)
    occ = np.zeros(grid, dtype=bool)
    occ[3:5, 2:4, :2] = True
    fields = rng.normal(0.0, 2.0, (4, *grid)).astype(np.float32)
    fields[3] = np.abs(fields[3])
    fields[:, occ] = 0.0
    attrs = sample_attrs(speed=4.2, wind_from_deg=250.0, dx=4.0, grid=list(grid), origin=[0.0, 0.0, 0.0],
                         geometry_source={"kind": "test"}, geometry_id="g0", engine="lbmpy", engine_version="2.0",
                         schedule={"steps": 100}, seed=seed, wall_time_s=1.5, verdict="stable",
                         sampling_error=[0.01, 0.2, 0.2, 0.05], converged=1, startup_flow_throughs=1.0,
                         averaging_flow_throughs=8.0, averaging={"mode": "converge"}, inflow={"speed": 4.2})
    stderr = np.abs(rng.normal(0.0, 0.05, (4, *grid))).astype(np.float32)
    stderr[:, occ] = 0.0
    return Sample(sample_id, rng.normal(size=grid).astype(np.float32), occ, fields, attrs, stderr=stderr)


def test_round_trip_keeps_arrays_and_metadata(tmp_path):
    written = [make_sample("a", 1), make_sample("b", 2)]
    path = write_shard(tmp_path / "shard-000.h5", written)
    assert sample_ids(path) == ["a", "b"] and list_shards(tmp_path) == [path]
    read = list(iter_samples(path))
    for w, r in zip(written, read):
        np.testing.assert_array_equal(w.fields, r.fields)
        np.testing.assert_array_equal(w.occupancy, r.occupancy)
        np.testing.assert_array_equal(w.stderr, r.stderr)
        assert r.attrs["speed"] == 4.2 and r.attrs["grid"] == [8, 6, 4] and r.attrs["schema_version"] == 2
        assert r.sampling_error == {"u": 0.01, "v": 0.2, "w": 0.2, "k": 0.05} and r.attrs["converged"] == 1
    with h5py.File(path) as f:
        dset = f["samples/a/u"]
        assert dset.chunks == (8, 6, 4) and dset.compression == "gzip"


def test_float16_error_is_within_the_documented_bound(tmp_path):
    sample = make_sample()
    path = write_shard(tmp_path / "half.h5", [sample], flow_dtype="float16")
    (back,) = iter_samples(path)
    rel = np.abs(back.fields - sample.fields) / np.maximum(np.abs(sample.fields), 1e-3)
    assert rel.max() <= 2.0**-11 * 1.01


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda s: s.fields.__setitem__((0, 0, 0, 0), np.nan), "u holds 1 NaN"),
        (lambda s: s.attrs.pop("seed"), "missing attributes \\['seed'\\]"),
        (lambda s: s.attrs.__setitem__("verdict", "unstable: NaN at step 800"), "unstable runs never enter"),
        (lambda s: s.attrs.__setitem__("speed", -1.0), "speed"),
        (lambda s: setattr(s, "sdf", s.sdf[:-1]), "sdf shape"),
    ],
)
def test_bad_samples_are_refused_and_nothing_is_written(tmp_path, change, message):
    good, bad = make_sample("good"), make_sample("bad")
    change(bad)
    with pytest.raises(ShardError, match=message):
        write_shard(tmp_path / "x.h5", [good, bad])
    assert list(tmp_path.iterdir()) == []


def test_existing_shards_are_never_overwritten(tmp_path):
    path = write_shard(tmp_path / "s.h5", [make_sample("a")])
    with pytest.raises(ShardError, match="exists already"):
        write_shard(path, [make_sample("b")])
    assert sample_ids(path) == ["a"]


def test_a_full_disk_leaves_no_shard_and_no_temporary_file(tmp_path, monkeypatch):
    real = h5py.Group.create_dataset
    calls = {"n": 0}

    def failing(self, name, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 9:  # mid-way through the second sample
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with pytest.raises(OSError, match="No space left"):
        write_shard(tmp_path / "full.h5", [make_sample("a"), make_sample("b")])
    assert list(tmp_path.iterdir()) == []


def test_reading_names_the_broken_sample(tmp_path):
    path = write_shard(tmp_path / "s.h5", [make_sample("a"), make_sample("b")])
    with h5py.File(path, "a") as f:
        del f["samples/b/k"]
    with pytest.raises(ShardError, match="sample 'b' in s.h5: missing arrays \\['k'\\]"):
        list(iter_samples(path))
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file")
    with pytest.raises(ShardError, match="cannot open shard"):
        sample_ids(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "something-else"
    with pytest.raises(ShardError, match="not a windplan CFD shard"):
        sample_ids(other)
    with h5py.File(path, "a") as f:
        f.attrs["schema_version"] = shards.SCHEMA_VERSION + 1
    with pytest.raises(ShardError, match=r"schema version 3; this windplan reads versions \[1, 2\]"):
        sample_ids(path)


def test_shards_get_the_usual_file_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        path = write_shard(tmp_path / "s.h5", [make_sample("a")])
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def _write_version_1(path, sample):
    """A shard as dataset-v2 wrote it (schema version 1: no standard errors, no error attributes)."""
    with h5py.File(path, "w") as f:
        f.attrs.update(schema=shards.SCHEMA, schema_version=1, windplan_version="0.1.0", created_utc="2026-12-01")
        g = f.create_group(f"samples/{sample.sample_id}")
        g.create_dataset("sdf", data=sample.sdf)
        g.create_dataset("occupancy", data=sample.occupancy.astype(np.uint8))
        for name, arr in zip("uvwk", sample.fields):
            g.create_dataset(name, data=arr)
        attrs = {k: v for k, v in sample.attrs.items() if k in shards.SAMPLE_ATTRS}
        attrs["schema_version"] = 1
        g.attrs.update({k: (np.asarray(v) if isinstance(v, list) else v) for k, v in attrs.items()})


def test_version_1_shards_stay_readable_without_errors(tmp_path):
    sample = make_sample("old")
    _write_version_1(tmp_path / "v1.h5", sample)
    (read,) = iter_samples(tmp_path / "v1.h5")
    np.testing.assert_array_equal(read.fields, sample.fields)
    assert read.stderr is None and read.sampling_error is None and read.schema_version == 1


def test_a_version_2_sample_without_errors_is_refused_before_writing(tmp_path):
    sample = make_sample()
    sample.stderr = None
    with pytest.raises(ShardError, match="needs its standard errors"):
        write_shard(tmp_path / "no-errors.h5", [sample])
    assert list(tmp_path.iterdir()) == []
    sample = make_sample()
    del sample.attrs["sampling_error"]
    with pytest.raises(ShardError, match="missing attributes \\['sampling_error'\\]"):
        write_shard(tmp_path / "no-attr.h5", [sample])
    assert list(tmp_path.iterdir()) == []
