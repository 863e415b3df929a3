"""Shared fixtures: tiny real inputs built with the project's own code."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from windplan.data.synthetic import write_synthetic_dataset

matplotlib.use("Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("WINDPLAN_ROOT", str(REPO_ROOT))


@pytest.fixture()
def two_box_occupancy() -> np.ndarray:
    """A 24 x 16 x 10 grid with two box buildings of 4 and 7 cells height."""
    occ = np.zeros((24, 16, 10), dtype=bool)
    occ[5:9, 4:8, :4] = True
    occ[14:18, 9:13, :7] = True
    return occ


@pytest.fixture(scope="session")
def shard_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 geometries x 2 speeds at 16 x 16 x 8 (dx 4 m), winds from 270 and 180, 2 samples per shard."""
    out = tmp_path_factory.mktemp("shards")
    write_synthetic_dataset(out, n_geometries=6, speeds=(2.0, 5.0), grid=(16, 16, 8), wind_from_deg=(270.0, 180.0))
    return out


def write_version_1(source: Path, out: Path) -> Path:
    """Copies of the shards in ``source`` as dataset-v2 wrote them (schema version 1: no standard errors,
    no error attributes), in ``out``."""
    import h5py

    from windplan.cfd import shards

    out.mkdir(parents=True, exist_ok=True)
    for path in shards.list_shards(source):
        with h5py.File(path, "r") as src, h5py.File(out / path.name, "w") as dst:
            dst.attrs.update(schema=shards.SCHEMA, schema_version=1, windplan_version="0.1.0", created_utc="2026-12-01")
            for sid, group in src["samples"].items():
                g = dst.create_group(f"samples/{sid}")
                for name in shards.ARRAYS:
                    g.create_dataset(name, data=group[name][...])
                attrs = {k: v for k, v in group.attrs.items() if k in shards.SAMPLE_ATTRS}
                attrs["schema_version"] = 1
                g.attrs.update(attrs)
    return out


@pytest.fixture(scope="session")
def noisy_shard_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``shard_dir``'s geometries and speeds with sampling noise (``noise=0.2``: standard errors of
    0.2 sqrt(2k/3) in u, v, w and 0.4 k in k), the fields one draw of them (schema v2)."""
    out = tmp_path_factory.mktemp("noisy")
    write_synthetic_dataset(out, n_geometries=6, speeds=(2.0, 5.0), grid=(16, 16, 8), wind_from_deg=(270.0, 180.0),
                            noise=0.2)
    return out


@pytest.fixture(scope="session")
def v1_shard_dir(shard_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``shard_dir`` as schema-v1 shards (dataset-v2's format: no sampling errors)."""
    return write_version_1(shard_dir, tmp_path_factory.mktemp("v1"))


@pytest.fixture(scope="session")
def trained_checkpoint(shard_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A width-4, depth-3 surrogate at dx 4 m after two real training steps, saved by Lightning."""
    import lightning as L

    from windplan.data.datamodule import ShardDataModule
    from windplan.model.module import SurrogateModule

    L.seed_everything(0)
    dm = ShardDataModule(shard_dir, multiple=4, val=2 / 12, test=2 / 12)
    dm.setup("fit")
    module = SurrogateModule(dm.stats.as_dict(), dm.dx, width=4, depth=3, emb_dim=8, lr=1e-3)
    out = tmp_path_factory.mktemp("ckpt")
    trainer = L.Trainer(accelerator="cpu", max_steps=2, limit_val_batches=1, num_sanity_val_steps=0, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=out)
    trainer.fit(module, datamodule=dm)
    path = out / "model.ckpt"
    trainer.save_checkpoint(path)
    return path
