"""The surrogate's LightningDataModule: shards -> geometry splits -> statistics -> batches."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
from torch.utils.data import DataLoader

from windplan.data.cache import decide_cache, gib, sample_bytes
from windplan.data.dataset import SampleRef, ShardDataset, Skipped, index_shards
from windplan.data.errors import DataError
from windplan.data.splits import SPLITS, geometries_of, heldout_geometries, split_by_geometry
from windplan.data.stats import NormStats, compute_stats
from windplan.data.transforms import padded_shape

log = logging.getLogger(__name__)


class ShardDataModule(L.LightningDataModule):
    """Geometry-split train / val / test loaders over a directory of CFD shards.

    Parameters
    ----------
    data_dir
        Directory of ``*.h5`` shards (:mod:`windplan.cfd.shards`).
    multiple
        Every grid axis is padded (or cropped) to a multiple of this: ``2 ** (depth - 1)``
        of the network (:attr:`windplan.model.film_unet.FilmUNet.multiple`).
    grid
        Fixed grid ``(X, Y, Z)`` to crop / pad every sample to (multiples of ``multiple``);
        None pads each axis of the largest sample up to the next multiple.
    val, test
        Split sizes: fractions of the samples in [0, 1) or sample counts (paper: 256, 64).
        Whole geometries go to one split (:func:`windplan.data.splits.split_by_geometry`).
    seed
        Seed of the split (independent of the training seed, so a sweep keeps its split).
    batch_size, num_workers, pin_memory
        DataLoader options (``num_workers`` 0 loads in the training process: with the cache, an item is a
        crop and a copy, cheaper than a worker's inter-process transfer).
    augment
        Mirror training samples across y (with v negated) with probability 1/2.
    stats_max_samples
        Compute statistics from at most this many training samples (a seeded subset):
        reading all 3,072 paper samples would take longer than an epoch. None: all.
    check_finite
        Read every array once while indexing and skip samples holding NaN/Inf (with a
        warning). Without it, such a sample raises a :class:`~windplan.cfd.shards.ShardError`
        naming it when it is first read.
    stats
        Statistics to use instead of computing them (evaluation of a trained model).
    dx
        Keep only the samples of this grid spacing [m] (None: the directory must hold one).
    heldout_families
        Geometry families (:func:`windplan.geometry.procedural.family_of`: a procedural family,
        ``osm``, ``scenario1-variant``...) that go whole to the ``heldout`` split, never trained on.
    heldout_geometries
        Glob patterns of geometry ids that go to the ``heldout`` split too (e.g. the map tiles
        of one district).
    k_transform
        How the network sees k (:data:`windplan.data.stats.K_TRANSFORMS`), stored with the statistics.
    cache
        Keep the train and val splits decompressed in memory after one read at :meth:`setup`
        (:data:`windplan.data.cache.CACHE_MODES`): ``auto`` if they take at most half the memory
        available, else stream (one log line says so); ``memory`` always (a one-line
        :class:`DataError` with both sizes if they do not fit); ``none`` stream from the shards.
    stderr
        Serve each sample's standard errors (``stderr``, ``converged`` in every item) for noise-aware
        training; every train and val sample must carry them (shard schema v2).
    """

    def __init__(
        self,
        data_dir: str | os.PathLike[str],
        multiple: int = 8,
        grid: Sequence[int] | None = None,
        val: float = 0.1,
        test: float = 0.1,
        seed: int = 0,
        batch_size: int = 1,
        num_workers: int = 0,
        pin_memory: bool = False,
        augment: bool = True,
        stats_max_samples: int | None = 256,
        check_finite: bool = True,
        stats: NormStats | dict[str, Any] | None = None,
        dx: float | None = None,
        heldout_families: Sequence[str] = (),
        heldout_geometries: Sequence[str] = (),
        k_transform: str = "linear",
        cache: str = "auto",
        stderr: bool = False,
    ) -> None:
        super().__init__()
        self.data_dir = Path(data_dir)
        self.multiple = int(multiple)
        self.grid_request = None if grid is None else tuple(int(n) for n in grid)
        self.val, self.test, self.seed = val, test, int(seed)
        self.batch_size, self.num_workers, self.pin_memory = int(batch_size), int(num_workers), bool(pin_memory)
        self.augment = bool(augment)
        self.stats_max_samples = stats_max_samples
        self.check_finite = bool(check_finite)
        self.stats: NormStats | None = NormStats.from_dict(stats) if isinstance(stats, dict) else stats
        self.refs: list[SampleRef] = []
        self.skipped: list[Skipped] = []
        self.split: dict[str, list[SampleRef]] = {}
        self.grid: tuple[int, int, int] | None = None
        self.dx: float | None = None
        self.dx_request = None if dx is None else float(dx)
        self.heldout_families = [str(f) for f in heldout_families or ()]
        self.heldout_patterns = [str(p) for p in heldout_geometries or ()]
        self.k_transform = str(k_transform)
        self.cache = str(cache)
        self.stderr = bool(stderr)
        self._datasets: dict[str, ShardDataset] = {}

    # --- indexing and splitting ----------------------------------------------------------
    def prepare_split(self) -> None:
        """Index the shards and split them by geometry (idempotent; cheap: no array is read
        unless ``check_finite``)."""
        if self.split:
            return
        self.refs, self.skipped = index_shards(self.data_dir, check_finite=self.check_finite, dx=self.dx_request)
        ids = [r.geometry_id for r in self.refs]
        if self.heldout_families:
            from windplan.geometry.procedural import FAMILIES

            known = set(FAMILIES) | {r.family for r in self.refs}
            unknown = [f for f in self.heldout_families if f not in known]
            if unknown:
                raise DataError(f"held-out families {unknown} are neither procedural families nor in {self.data_dir} "
                                f"(it holds {sorted({r.family for r in self.refs})})")
        held = heldout_geometries(ids, self.heldout_families, families_of=[r.family for r in self.refs],
                                  patterns=self.heldout_patterns)
        idx = split_by_geometry(ids, val=self.val, test=self.test, seed=self.seed, heldout=held)
        self.split = {name: [self.refs[i] for i in idx[name]] for name in SPLITS}
        geoms = geometries_of(ids, idx)
        self.dx = self.refs[0].dx
        shapes = np.array([r.grid for r in self.refs])
        self.grid = padded_shape(shapes.max(axis=0), self.multiple, self.grid_request)
        log.info("dataset %s: %d samples (%d skipped), dx %g m, grid %s; split %s", self.data_dir, len(self.refs),
                 len(self.skipped), self.dx, "x".join(map(str, self.grid)),
                 ", ".join(f"{n} {len(self.split[n])} samples / {len(geoms[n])} geometries" for n in SPLITS))

    def setup(self, stage: str | None = None) -> None:
        """Split, fill the cache (when fitting, see ``cache``), then compute the statistics on the training split
        unless they were given."""
        self.prepare_split()
        if stage in (None, "fit") and not self._datasets:
            self.fill_cache()
        if self.stats is None:
            self.stats = self.compute_stats()

    def fill_cache(self) -> bool:
        """Decompress the train and val splits into memory if ``cache`` says so; returns whether it did."""
        splits = [n for n in ("train", "val") if self.split.get(n)]
        n = sum(len(self.split[s]) for s in splits)
        need = sum(sample_bytes(r.grid, self.stderr) for s in splits for r in self.split[s])
        if not decide_cache(self.cache, need, f"the {' and '.join(splits)} splits ({n} samples)"):
            return False
        t0 = time.perf_counter()
        held = 0
        for name in splits:
            ds = self.dataset(name)
            held += ds.fill_cache()
            self._datasets[name] = ds
        log.info("cached %d samples of the %s splits in memory: %s, read in %.1f s", n, "/".join(splits), gib(held),
                 time.perf_counter() - t0)
        return True

    def compute_stats(self) -> NormStats:
        """Normalisation statistics from (a seeded subset of) the training split only."""
        train = self.split["train"]
        if self.stats_max_samples is not None and len(train) > self.stats_max_samples:
            pick = np.sort(np.random.default_rng(self.seed).choice(len(train), self.stats_max_samples, replace=False))
            train = [train[i] for i in pick]
        cached = self._datasets.get("train")
        if cached is not None:  # the same samples, already decompressed
            pick = {id(r) for r in train}
            samples = (s for s, r in zip(cached.iter_model_frame(), cached.refs) if id(r) in pick)
        else:
            samples = ShardDataset(train, self.grid, augment=False).iter_model_frame()  # type: ignore[arg-type]
        stats = compute_stats(samples, dx=self.dx, k_transform=self.k_transform, grid=self.grid)
        log.info("normalisation statistics from %d training samples: %s", stats.n_samples, stats)
        return stats

    # --- loaders -------------------------------------------------------------------------
    def dataset(self, split: str, augment: bool | None = None) -> ShardDataset:
        """The :class:`ShardDataset` of ``split`` (train / val / test); raises if it is empty."""
        self.prepare_split()
        if split not in SPLITS:
            raise DataError(f"unknown split {split!r}; use one of {SPLITS}")
        refs = self.split[split]
        if not refs:
            raise DataError(f"split {split!r} is empty ({split}={getattr(self, split, 0)!r}, "
                            f"{len({r.geometry_id for r in self.refs})} geometries in {self.data_dir})")
        aug = (split == "train" and self.augment) if augment is None else augment
        cached = self._datasets.get(split)
        if cached is not None and cached.augment == aug:
            return cached
        return ShardDataset(refs, self.grid, augment=aug, stderr=self.stderr)  # type: ignore[arg-type]

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        return DataLoader(self.dataset(split), batch_size=self.batch_size, shuffle=shuffle,
                          num_workers=self.num_workers, pin_memory=self.pin_memory,
                          persistent_workers=self.num_workers > 0, drop_last=False)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)
