"""HDF5 shard schema of the CFD dataset, written down once (mirrored in ``data/README.md``).

A shard is one HDF5 file holding a few samples, one group each::

    /                          attrs: schema, schema_version, windplan_version, created_utc
    /samples/<sample_id>/      attrs: the sample's metadata (SAMPLE_ATTRS)
        sdf        float32 (nx, ny, nz)  signed distance [m], ground excluded
        occupancy  uint8   (nx, ny, nz)  1 inside buildings
        u, v, w    float32 or float16 (nx, ny, nz)  time-averaged velocity [m/s], world frame
        k          float32 or float16 (nx, ny, nz)  turbulent kinetic energy [m^2/s^2]
        u_se, v_se, w_se, k_se   (version 2) the standard error of each mean [its unit]

Version 2 (this writer) adds the sampling error of every sample: the four ``*_se`` arrays and
the attributes of :data:`SAMPLE_ATTRS_V2` (relative errors per channel, whether the
convergence targets were met, start-up and averaging lengths, the inflow with its
turbulence). Version 1 shards (dataset-v2) stay readable; their samples have no errors
(``Sample.stderr`` is None).

Axis order and units follow :mod:`windplan.conventions`. Every dataset is stored as a
single chunk (one sample per chunk) with gzip compression, so reading one sample reads
one chunk per array. Solid cells hold 0 in u, v, w and k.

float16 flow fields halve the size; their rounding error is a relative 2^-11 (≈ 4.9e-4)
of each value, far below the surrogate's error, and values above 65,504 are refused.

Writes are atomic: a shard is written to a temporary file in the same directory and
renamed into place only when complete, so a killed run or a full disk never leaves a
half-written shard under the final name.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windplan import __version__
from windplan.conventions import FIELD_CHANNELS
from windplan.errors import WindplanError
from windplan.files import atomic_path

SCHEMA = "windplan.cfd-shard"
SCHEMA_VERSION = 2
#: Schema versions this code reads.
READABLE_VERSIONS: tuple[int, ...] = (1, 2)
SHARD_SUFFIX = ".h5"
ARRAYS: tuple[str, ...] = ("sdf", "occupancy", *FIELD_CHANNELS)
#: Standard-error arrays of schema version 2, in the order of FIELD_CHANNELS.
ERROR_ARRAYS: tuple[str, ...] = tuple(f"{c}_se" for c in FIELD_CHANNELS)

#: Metadata every sample carries, with its meaning and unit.
SAMPLE_ATTRS: dict[str, str] = {
    "speed": "incident free-stream speed at the reference height [m/s]",
    "wind_from_deg": "meteorological wind direction [deg]",
    "dx": "grid spacing [m]",
    "grid": "grid shape (nx, ny, nz)",
    "origin": "world coordinates of the grid's lower corner [m]",
    "geometry_source": "JSON provenance of the geometry (kind, file, parameters)",
    "geometry_id": "identifier of the geometry; dataset splits group by it",
    "engine": "CFD engine (lbmpy or xlb)",
    "engine_version": "version of the engine package",
    "schedule": "JSON of the step schedule (steps, averaging start and interval)",
    "seed": "random seed of the sample",
    "wall_time_s": "wall-clock time of the simulation [s]",
    "verdict": "stability verdict; only 'stable' samples are ever written",
    "schema_version": "version of this schema",
}

#: Metadata schema version 2 adds (the sampling error of the sample's averages).
SAMPLE_ATTRS_V2: dict[str, str] = {
    "sampling_error": "relative sampling error ||se|| / ||mean|| over the fluid of u, v, w, k (4 floats)",
    "converged": "1: the convergence targets were met; 0: the run reached its cap without (kept, flagged); "
                 "-1: a fixed schedule without targets",
    "startup_flow_throughs": "start-up before the averages [flow-through times of the reference speed]",
    "averaging_flow_throughs": "length of the averages [flow-through times]",
    "averaging": "JSON of how the averages were taken (windplan.cfd.solver.Averaging)",
    "inflow": "JSON of the inflow (log law, roughness, synthetic turbulence or null)",
}


def required_attrs(schema_version: int) -> tuple[str, ...]:
    """Attribute names a sample of ``schema_version`` must carry."""
    return tuple(SAMPLE_ATTRS) + (tuple(SAMPLE_ATTRS_V2) if schema_version >= 2 else ())


class ShardError(WindplanError, ValueError):
    """A shard or sample that does not follow the schema (named in the message)."""


@dataclass
class Sample:
    """One CFD sample: geometry inputs, time-averaged flow and metadata.

    ``fields`` is ``(4, nx, ny, nz)`` in the order of :data:`FIELD_CHANNELS` (u, v, w [m/s],
    k [m^2/s^2]); ``sdf`` [m] and ``occupancy`` are ``(nx, ny, nz)``; ``stderr`` is the standard
    error of each channel of ``fields`` ``(4, nx, ny, nz)`` [its unit], None for a version-1 sample.
    """

    sample_id: str
    sdf: np.ndarray
    occupancy: np.ndarray
    fields: np.ndarray
    attrs: dict[str, Any] = field(default_factory=dict)
    stderr: np.ndarray | None = None

    @property
    def schema_version(self) -> int:
        return int(self.attrs.get("schema_version", SCHEMA_VERSION))

    @property
    def sampling_error(self) -> dict[str, float] | None:
        """Channel -> relative sampling error of this sample (None for version 1)."""
        if "sampling_error" not in self.attrs:
            return None
        return dict(zip(FIELD_CHANNELS, (float(v) for v in self.attrs["sampling_error"])))

    def validate(self, where: str = "") -> None:
        """Raise :class:`ShardError` naming the problem if the sample breaks the schema."""
        label = f"sample {self.sample_id!r}{where}"
        grid = tuple(np.shape(self.occupancy))
        if len(grid) != 3:
            raise ShardError(f"{label}: occupancy must be (nx, ny, nz), got {grid}")
        if np.shape(self.sdf) != grid:
            raise ShardError(f"{label}: sdf shape {np.shape(self.sdf)} differs from occupancy {grid}")
        if np.shape(self.fields) != (len(FIELD_CHANNELS), *grid):
            raise ShardError(f"{label}: fields must be {(len(FIELD_CHANNELS), *grid)}, got {np.shape(self.fields)}")
        arrays = [("sdf", self.sdf), *zip(FIELD_CHANNELS, self.fields)]
        if self.stderr is not None:
            if np.shape(self.stderr) != np.shape(self.fields):
                raise ShardError(f"{label}: stderr must be {np.shape(self.fields)}, got {np.shape(self.stderr)}")
            arrays += list(zip(ERROR_ARRAYS, self.stderr))
        elif self.schema_version >= 2:
            raise ShardError(f"{label}: a schema version {self.schema_version} sample needs its standard errors "
                             f"{list(ERROR_ARRAYS)}")
        for name, arr in arrays:
            bad = ~np.isfinite(arr)
            if bad.any():
                raise ShardError(f"{label}: {name} holds {int(bad.sum())} NaN/Inf values")
        missing = [key for key in required_attrs(self.schema_version) if key not in self.attrs]
        if missing:
            raise ShardError(f"{label}: missing attributes {missing}")
        if self.attrs["verdict"] != "stable":
            raise ShardError(f"{label}: verdict {self.attrs['verdict']!r}; unstable runs never enter a shard")
        speed = float(self.attrs["speed"])
        if not math.isfinite(speed) or speed < 0:
            raise ShardError(f"{label}: speed must be a finite number >= 0, got {speed}")


def sample_attrs(**values: Any) -> dict[str, Any]:
    """Metadata for a sample, with dicts (geometry source, schedule) encoded as JSON and the schema version set."""
    out = dict(values, schema_version=SCHEMA_VERSION)
    for key in ("geometry_source", "schedule", "averaging", "inflow"):
        if key in out and not isinstance(out[key], str):
            out[key] = json.dumps(out[key], sort_keys=True, default=str)
    return out


def exact_error_attrs(inflow: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The version-2 error attributes of fields known exactly (analytic or synthetic): zero errors, no averaging."""
    return {"sampling_error": [0.0] * len(FIELD_CHANNELS), "converged": -1, "startup_flow_throughs": 0.0,
            "averaging_flow_throughs": 0.0, "averaging": {"mode": "exact", "reason": "fields known exactly"},
            "inflow": dict(inflow or {})}


def write_shard(path: str | os.PathLike[str], samples: Sequence[Sample], flow_dtype: str = "float32") -> Path:
    """Write ``samples`` to a new shard at ``path`` atomically (temporary file, then rename).

    Every sample is validated first, so nothing is written if any breaks the schema.
    An existing shard at ``path`` is never overwritten. On any error (a full disk
    included) the temporary file is removed and the error re-raised.
    """
    import h5py

    path = Path(path)
    if path.suffix != SHARD_SUFFIX:
        raise ShardError(f"a shard's name must end in {SHARD_SUFFIX}: {path}")
    if path.exists():
        raise ShardError(f"shard {path} exists already; shards are never overwritten")
    if flow_dtype not in ("float32", "float16"):
        raise ShardError(f"flow_dtype must be float32 or float16, got {flow_dtype!r}")
    if not samples:
        raise ShardError("a shard needs at least one sample")
    ids = [s.sample_id for s in samples]
    if len(set(ids)) != len(ids):
        raise ShardError(f"duplicate sample ids in one shard: {sorted({i for i in ids if ids.count(i) > 1})}")
    for s in samples:
        s.validate()
        if s.schema_version != SCHEMA_VERSION:
            raise ShardError(f"sample {s.sample_id!r} is schema version {s.schema_version}; "
                             f"this windplan writes version {SCHEMA_VERSION}")
        if flow_dtype == "float16" and np.abs(s.fields).max() > np.finfo(np.float16).max:
            raise ShardError(f"sample {s.sample_id!r}: values exceed the float16 range")
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs.update(schema=SCHEMA, schema_version=SCHEMA_VERSION, windplan_version=__version__,
                       created_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        root = f.create_group("samples")
        for s in samples:
            g = root.create_group(s.sample_id)
            grid = s.occupancy.shape
            opts = {"chunks": grid, "compression": "gzip", "compression_opts": 4, "shuffle": True}
            g.create_dataset("sdf", data=np.asarray(s.sdf, np.float32), **opts)
            g.create_dataset("occupancy", data=np.asarray(s.occupancy, np.uint8), **opts)
            for name, arr in zip(FIELD_CHANNELS, s.fields):
                g.create_dataset(name, data=np.asarray(arr, flow_dtype), **opts)
            for name, arr in zip(ERROR_ARRAYS, s.stderr):
                g.create_dataset(name, data=np.asarray(arr, flow_dtype), **opts)
            g.attrs.update({k: _h5_value(v) for k, v in s.attrs.items()})
    return path


def _h5_value(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return np.asarray(value)
    if isinstance(value, Mapping):
        return json.dumps(value, sort_keys=True, default=str)
    return value


def check_header(f: Any, path: str | os.PathLike[str]) -> None:
    """Refuse an open HDF5 file that is not a windplan shard of the schema version this code reads (ShardError)."""
    if f.attrs.get("schema") != SCHEMA or "samples" not in f:
        raise ShardError(f"{path} is not a windplan CFD shard (schema {f.attrs.get('schema')!r})")
    version = int(f.attrs.get("schema_version", -1))
    if version not in READABLE_VERSIONS:
        raise ShardError(f"{path} has schema version {version}; this windplan reads versions {list(READABLE_VERSIONS)}")


def read_group(group: Any, where: str = "") -> Sample:
    """Read and validate one sample group of an open shard (raises :class:`ShardError` naming what is wrong)."""
    missing = [name for name in ARRAYS if name not in group]
    sample_id = group.name.rsplit("/", 1)[-1]
    if missing:
        raise ShardError(f"sample {sample_id!r}{where}: missing arrays {missing}")
    attrs = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in group.attrs.items()}
    fields = np.stack([np.asarray(group[name][...], np.float32) for name in FIELD_CHANNELS])
    stderr = None
    if all(name in group for name in ERROR_ARRAYS):
        stderr = np.stack([np.asarray(group[name][...], np.float32) for name in ERROR_ARRAYS])
    sample = Sample(sample_id, np.asarray(group["sdf"][...], np.float32), group["occupancy"][...].astype(bool),
                    fields, attrs, stderr)
    sample.validate(where)
    return sample


def sample_ids(path: str | os.PathLike[str]) -> list[str]:
    """The sample ids stored in a shard, without reading any array."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            check_header(f, path)
            return list(f["samples"].keys())
    except OSError as exc:
        raise ShardError(f"cannot open shard {path}: {exc}") from exc


def iter_samples(path: str | os.PathLike[str]) -> Iterator[Sample]:
    """Yield every sample of a shard, validated."""
    import h5py

    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ShardError(f"cannot open shard {path}: {exc}") from exc
    with f:
        check_header(f, path)
        for sid in f["samples"]:
            yield read_group(f["samples"][sid], where=f" in {path.name}")


def list_shards(directory: str | os.PathLike[str]) -> list[Path]:
    """Shards in ``directory`` (sorted; temporary files of unfinished writes are not shards)."""
    return sorted(p for p in Path(directory).glob(f"*{SHARD_SUFFIX}") if not p.name.startswith("."))
