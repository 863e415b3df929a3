"""Lazy, geometry-split access to a directory of CFD shards for the surrogate.

Samples are indexed from attributes alone (no array is read), read on demand with one
h5py handle per worker process (opened in the worker, never pickled), rotated into the
model frame, optionally mirrored, and fitted to the network's grid. Everything returned
is in physical units; the LightningModule normalises with the statistics it carries.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from windplan.cfd.shards import (
    ARRAYS,
    ERROR_ARRAYS,
    Sample,
    ShardError,
    check_header,
    list_shards,
    read_group,
    required_attrs,
)
from windplan.checks import check_number
from windplan.data.cache import SampleCache
from windplan.data.errors import DataError
from windplan.data.frames import ModelFrameSample, model_frame
from windplan.data.transforms import fit_grid, mirror_y
from windplan.geometry.procedural import family_of

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SampleRef:
    """Where one sample lives, and the metadata needed to split and batch it."""

    shard: Path
    sample_id: str
    geometry_id: str
    speed: float
    wind_from_deg: float
    dx: float
    grid: tuple[int, int, int]
    origin: tuple[float, float, float]
    family: str = "unknown"  # the geometry's family (windplan.geometry.procedural.family_of)
    has_stderr: bool = False  # the sample carries standard errors (shard schema >= 2)
    converged: int = -1  # schema 2: 1 converged, 0 reached its cap unconverged, -1 fixed schedule or schema 1

    @property
    def label(self) -> str:
        """``shard.h5:sample_id``, the name used in logs and errors."""
        return f"{self.shard.name}:{self.sample_id}"


@dataclass(frozen=True)
class Skipped:
    """A shard or sample left out of the index, and why."""

    shard: Path
    sample_id: str | None
    reason: str


def _ref_of(group: Any, path: Path) -> SampleRef:
    """Check one sample group's structure (arrays, attributes, shapes) without reading its arrays."""
    sid = group.name.rsplit("/", 1)[-1]
    where = f"sample {sid!r} in {path}"
    missing = [name for name in ARRAYS if name not in group]
    if missing:
        raise ShardError(f"{where}: missing arrays {missing}")
    attrs = dict(group.attrs)
    version = int(attrs.get("schema_version", 1))
    absent = [key for key in required_attrs(version) if key not in attrs]
    if absent:
        raise ShardError(f"{where}: missing attributes {absent}")
    if version >= 2 and any(name not in group for name in ERROR_ARRAYS):
        raise ShardError(f"{where}: missing arrays {[n for n in ERROR_ARRAYS if n not in group]}")
    if attrs["verdict"] != "stable":
        raise ShardError(f"{where}: verdict {attrs['verdict']!r}")
    shapes = {name: tuple(group[name].shape) for name in ARRAYS}
    grid = shapes["occupancy"]
    if len(grid) != 3 or any(s != grid for s in shapes.values()):
        raise ShardError(f"{where}: arrays have different shapes {shapes}")
    speed = check_number(attrs["speed"], f"{where}: speed", minimum=0, unit="m/s", error=ShardError)
    try:
        family = family_of(json.loads(attrs["geometry_source"]))
    except (TypeError, ValueError, KeyError, AttributeError):
        family = "unknown"
    return SampleRef(shard=path, sample_id=sid, geometry_id=str(attrs["geometry_id"]), speed=speed,
                     wind_from_deg=float(attrs["wind_from_deg"]), dx=float(attrs["dx"]),
                     grid=tuple(int(n) for n in grid),  # type: ignore[arg-type]
                     origin=tuple(float(v) for v in np.asarray(attrs["origin"]).ravel()),  # type: ignore[arg-type]
                     family=family, has_stderr=version >= 2, converged=int(attrs.get("converged", -1)))


def index_shards(directory: str | os.PathLike[str], check_finite: bool = True, dx: float | None = None) -> tuple[list[SampleRef], list[Skipped]]:
    """Index the usable samples of every shard in ``directory``.

    A shard that cannot be opened or is not a windplan shard, and a sample with missing
    arrays or attributes, mismatched shapes, or (with ``check_finite``, which reads every
    array once) NaN/Inf values, is skipped with a logged warning naming the shard and the
    sample; the other shards still load. With ``dx`` [m], only samples of that grid spacing
    are kept (a campaign directory may hold city and wind-tunnel samples; a surrogate learns
    one spacing). Returns ``(samples, skipped)``.

    Raises
    ------
    DataError
        If ``directory`` does not exist or holds no usable sample.
    """
    import h5py

    directory = Path(directory)
    if not directory.is_dir():
        raise DataError(f"dataset directory {directory} does not exist")
    refs: list[SampleRef] = []
    skipped: list[Skipped] = []
    other_spacing = 0
    shards = list_shards(directory)
    for path in shards:
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            skipped.append(Skipped(path, None, f"cannot open: {exc}"))
            log.warning("skipping shard %s: cannot open it (%s)", path, exc)
            continue
        with f:
            try:
                check_header(f, path)
            except ShardError as exc:
                skipped.append(Skipped(path, None, str(exc)))
                log.warning("skipping shard %s: %s", path, exc)
                continue
            for sid in f["samples"]:
                group = f["samples"][sid]
                try:
                    ref = _ref_of(group, path)
                    if check_finite:
                        read_group(group, where=f" in {path}")
                except (ShardError, OSError, KeyError, ValueError) as exc:
                    skipped.append(Skipped(path, sid, str(exc)))
                    log.warning("skipping sample %r of shard %s: %s", sid, path, exc)
                    continue
                if dx is None or math.isclose(ref.dx, dx, rel_tol=1e-9):
                    refs.append(ref)
                else:
                    other_spacing += 1
    if other_spacing:
        log.info("%s: left out %d samples at other spacings than dx = %g m", directory, other_spacing, dx)
    if not refs:
        raise DataError(f"no usable samples in {directory}: {len(shards)} shard(s), {len(skipped)} skipped "
                        f"({'; '.join(s.reason for s in skipped[:3]) or 'no *.h5 files'})")
    dxs = sorted({r.dx for r in refs})
    if len(dxs) > 1:
        raise DataError(f"samples in {directory} mix grid spacings {dxs} m; a surrogate learns one spacing: "
                        f"choose one with data.dx=<spacing>")
    return refs, skipped


class _Handles:
    """Open h5py files of the current process, reopened after a fork (handles never cross processes)."""

    def __init__(self) -> None:
        self._pid = -1
        self._files: dict[Path, Any] = {}

    def get(self, path: Path) -> Any:
        import h5py

        if self._pid != os.getpid():
            self._files = {}  # inherited handles belong to the parent; never reuse them
            self._pid = os.getpid()
        if path not in self._files:
            self._files[path] = h5py.File(path, "r")
        return self._files[path]

    def close(self) -> None:
        if self._pid == os.getpid():
            for f in self._files.values():
                f.close()
        self._files = {}

    def __getstate__(self) -> dict[str, Any]:
        return {"_pid": -1, "_files": {}}


def read_sample(ref: SampleRef, handles: _Handles | None = None) -> Sample:
    """Read one sample as stored, in the world frame (only its group, not the whole shard).

    Raises :class:`ShardError` naming the shard and the sample if its arrays are missing or
    hold NaN/Inf.
    """
    import h5py

    own = handles is None
    f = h5py.File(ref.shard, "r") if own else handles.get(ref.shard)
    try:
        return read_group(f["samples"][ref.sample_id], where=f" in {ref.shard}")
    finally:
        if own:
            f.close()


def read_model_frame(ref: SampleRef, handles: _Handles | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read one sample and return ``(sdf, fields, fluid)`` in the model frame, unpadded.

    Shapes ``(nx, ny, nz)``, ``(4, nx, ny, nz)``, ``(nx, ny, nz)``; see
    :func:`windplan.data.frames.model_frame_sample`. Raises :class:`ShardError` naming
    the shard and the sample if its arrays are missing or hold NaN/Inf.
    """
    s = read_model_frame_sample(ref, handles)
    return s.sdf, s.fields, s.fluid


def read_model_frame_sample(ref: SampleRef, handles: _Handles | None = None, stderr: bool = False) -> ModelFrameSample:
    """:func:`read_model_frame` as a :class:`~windplan.data.frames.ModelFrameSample`, with the standard errors
    in the model frame if ``stderr`` (None for a schema-v1 sample, which has none)."""
    sample = read_sample(ref, handles)
    return model_frame(sample.occupancy, sample.sdf, sample.fields, ref.dx, ref.origin, ref.wind_from_deg,
                       stderr=sample.stderr if stderr else None)


class ShardDataset(Dataset):
    """Map-style dataset over :class:`SampleRef` s, serving model-frame samples fitted to ``grid``.

    Each item is a dict of tensors in physical units:

    ``sdf`` (1, X, Y, Z) [m], padding holds the sample's largest distance ("far");
    ``fields`` (4, X, Y, Z) u, v, w [m/s, model frame], k [m^2/s^2], padding 0;
    ``fluid`` (1, X, Y, Z) float 1/0, 0 in solids, padding and cells outside the world domain;
    ``speed`` () [m/s]; ``index`` () position in this dataset; ``label`` str; and with ``stderr``:
    ``stderr`` (4, X, Y, Z) the standard errors of ``fields`` [their units], 0 in solids and padding,
    and ``converged`` () the sample's flag (1, 0 or -1, see :class:`SampleRef`).

    ``stderr`` needs every sample to carry errors (schema v2; :class:`DataError` naming the first
    that does not). :meth:`fill_cache` keeps every sample decompressed in memory; items are the
    same either way.
    """

    def __init__(self, refs: Sequence[SampleRef], grid: tuple[int, int, int], augment: bool = False,
                 stderr: bool = False) -> None:
        self.refs = list(refs)
        self.grid = tuple(grid)
        self.augment = augment
        self.stderr = bool(stderr)
        if self.stderr:
            missing = [r for r in self.refs if not r.has_stderr]
            if missing:
                raise DataError(f"noise-aware training needs each sample's sampling errors (shard schema v2), but "
                                f"{len(missing)} of {len(self.refs)} samples have none (schema v1, e.g. "
                                f"{missing[0].label}): train without them (model.noise=none)")
        self._handles = _Handles()
        self._cache: SampleCache | None = None

    def __len__(self) -> int:
        return len(self.refs)

    @property
    def cached(self) -> bool:
        return self._cache is not None

    def fill_cache(self) -> int:
        """Read and decompress every sample into memory once; returns the bytes held. Items then never
        touch the shards (the handles are closed)."""
        cache = SampleCache()
        for i in range(len(self.refs)):
            cache.put(i, self._read(i))
        self._handles.close()
        self._cache = cache
        return cache.nbytes

    def _read(self, index: int) -> ModelFrameSample:
        if self._cache is not None:
            return self._cache.get(index)
        return read_model_frame_sample(self.refs[index], self._handles, stderr=self.stderr)

    def __getitem__(self, index: int) -> dict[str, Any]:
        ref = self.refs[index]
        s = self._read(index)
        sdf, fields, fluid, se = s.sdf, s.fields, s.fluid, s.stderr
        # torch's RNG is seeded per worker by the DataLoader, so flips are reproducible under seed_everything.
        if self.augment and torch.rand(()) < 0.5:
            sdf, fields, fluid = mirror_y(sdf, fields, fluid)
            if se is not None:
                se = np.ascontiguousarray(se[:, :, ::-1, :])  # errors are magnitudes: v's keeps its sign
        far = float(sdf.max())
        item = {
            "sdf": torch.from_numpy(fit_grid(sdf[None], self.grid, far)),
            "fields": torch.from_numpy(fit_grid(fields, self.grid, 0.0)),
            "fluid": torch.from_numpy(fit_grid(fluid[None].astype(np.float32), self.grid, 0.0)),
            "speed": torch.tensor(ref.speed, dtype=torch.float32),
            "index": torch.tensor(index),
            "label": ref.label,
        }
        if self.stderr:
            item["stderr"] = torch.from_numpy(fit_grid(se, self.grid, 0.0))  # type: ignore[arg-type]
            item["converged"] = torch.tensor(ref.converged)
        return item

    def iter_model_frame(self) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
        """Unpadded, unaugmented ``(sdf, fields, fluid, speed)`` of every sample, in order."""
        for i, ref in enumerate(self.refs):
            s = self._read(i)
            yield s.sdf, s.fields, s.fluid, ref.speed
