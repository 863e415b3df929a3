"""Conservative no-fly-zone maps: threshold a (worst-case) challenge field."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from windplan.files import atomic_path

NOFLY_FORMAT = "windplan.nofly"
NOFLY_VERSION = 1


@dataclass(frozen=True)
class NoFlyZone:
    """Boolean voxel mask of forbidden cells.

    Attributes
    ----------
    mask
        Boolean ``(nx, ny, nz)``, True where flight is forbidden (buildings included).
    dx
        Grid spacing [m].
    origin
        World coordinates [m] of the lower corner of cell ``(0, 0, 0)``.
    threshold
        Challenge value above which a fluid cell is forbidden.
    meta
        Provenance (quantile, source, weights...), JSON-serialisable.
    """

    mask: np.ndarray
    dx: float
    origin: tuple[float, float, float]
    threshold: float
    meta: dict[str, Any]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write an ``.npz`` with the mask, spacing, origin, threshold and JSON metadata (atomically)."""
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # a file, not a name: savez would append .npz
            np.savez_compressed(fh, mask=self.mask, dx=np.float64(self.dx),
                                origin=np.asarray(self.origin, dtype=np.float64), threshold=np.float64(self.threshold),
                                meta=np.asarray(json.dumps({"format": NOFLY_FORMAT, "version": NOFLY_VERSION,
                                                            **self.meta})))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> NoFlyZone:
        """Read a map written by :meth:`save`; ValueError on a missing or foreign file."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                mask = data["mask"].astype(bool)
                dx = float(data["dx"])
                origin = tuple(float(v) for v in data["origin"])
                threshold = float(data["threshold"])
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"cannot read a no-fly zone from {os.fspath(path)!r}: {exc}") from exc
        if meta.pop("format", None) != NOFLY_FORMAT or meta.pop("version", None) != NOFLY_VERSION:
            raise ValueError(f"{os.fspath(path)!r} is not a {NOFLY_FORMAT} version {NOFLY_VERSION} file")
        return cls(mask=mask, dx=dx, origin=origin, threshold=threshold, meta=meta)  # type: ignore[arg-type]


def no_fly_zone(
    challenge: np.ndarray,
    occupancy: np.ndarray,
    *,
    dx: float,
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
    quantile: float | None = 0.95,
    threshold: float | None = None,
    meta: dict[str, Any] | None = None,
) -> NoFlyZone:
    """Forbid every building cell and every fluid cell whose challenge exceeds a threshold.

    Parameters
    ----------
    challenge
        Challenge field ``(nx, ny, nz)``, e.g. the cell-wise maximum of
        :func:`~windplan.challenge.flight_challenge` over several wind cases (worst case).
    occupancy
        Boolean ``(nx, ny, nz)``, True inside buildings (always forbidden).
    dx, origin
        Grid spacing [m] and lower corner [m], stored with the map.
    quantile
        Forbid fluid cells above this quantile (0..1) of the challenge over fluid cells.
        Ignored when ``threshold`` is given.
    threshold
        Absolute challenge value; fluid cells strictly above it are forbidden.
    meta
        Extra provenance stored with the map.

    Returns
    -------
    NoFlyZone
    """
    f = np.asarray(challenge, dtype=np.float64)
    occ = np.asarray(occupancy, dtype=bool)
    if f.shape != occ.shape:
        raise ValueError(f"challenge {f.shape} and occupancy {occ.shape} must have the same shape")
    fluid = ~occ
    if np.isnan(f[fluid]).any():
        raise ValueError("challenge contains NaN in fluid cells")
    info: dict[str, Any] = dict(meta or {})
    if threshold is None:
        if quantile is None or not 0.0 <= quantile <= 1.0:
            raise ValueError(f"quantile must lie in [0, 1], got {quantile!r}")
        values = f[fluid]
        threshold = float(np.quantile(values, quantile)) if values.size else np.inf
        info["quantile"] = float(quantile)
    mask = occ | (f > float(threshold))
    info["forbidden_fraction"] = float(mask.mean())
    return NoFlyZone(mask=mask, dx=float(dx), origin=tuple(float(v) for v in origin), threshold=float(threshold), meta=info)  # type: ignore[arg-type]
