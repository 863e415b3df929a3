"""Synthetic but physically shaped CFD shards, for tests, benchmarks and smoke runs.

Until the LBM dataset exists, these stand in for it: box buildings on random footprints,
a log-law inflow scaled by the incident speed, velocity deficits and raised turbulence in
the wakes, flow deflected over and around buildings, and zero flow inside them. Velocities
scale with the incident speed U and TKE with U^2, as in the real dataset. Fields are made
in the model frame and turned into the world frame of the sample's wind direction exactly
as the CFD stage does (:func:`windplan.geometry.rotation.fields_to_world`), then written
with the project's own :func:`windplan.cfd.shards.write_shard`. Not a flow solver.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from windplan.cfd.shards import Sample, exact_error_attrs, sample_attrs, write_shard
from windplan.conventions import cell_centres
from windplan.geometry.rotation import fields_to_world, to_model_frame
from windplan.geometry.scene import Scene
from windplan.geometry.sdf import signed_distance

KAPPA = 0.41  # von Karman constant
Z0 = 0.5  # roughness length of an urban surface [m]


def box_occupancy(grid: Sequence[int], rng: np.random.Generator, n_boxes: int = 3) -> np.ndarray:
    """Boolean ``(nx, ny, nz)`` occupancy of ``n_boxes`` random box buildings clear of the inlet and outlet."""
    nx, ny, nz = grid
    occ = np.zeros((nx, ny, nz), dtype=bool)
    for _ in range(n_boxes):
        sx, sy = rng.integers(2, max(3, nx // 4) + 1), rng.integers(2, max(3, ny // 4) + 1)
        x0 = rng.integers(2, max(3, nx - sx - 2))
        y0 = rng.integers(1, max(2, ny - sy - 1))
        h = rng.integers(1, max(2, int(0.7 * nz)) + 1)
        occ[x0:x0 + sx, y0:y0 + sy, :h] = True
    return occ


def model_frame_flow(occupancy: np.ndarray, dx: float, speed: float) -> np.ndarray:
    """Physically shaped mean flow ``(4, nx, ny, nz)`` over model-frame ``occupancy`` for speed ``speed``.

    u [m/s] follows the log law, normalised to ``speed`` at the top of the domain, with a
    deficit in the downstream shadow of each column of buildings; w [m/s] rises upstream
    of buildings and sinks in their lee; v [m/s] is the spanwise deflection around them;
    k [m^2/s^2] is a background 1 % turbulence intensity plus a wake and shear-layer peak.
    """
    nx, ny, nz = occupancy.shape
    z = cell_centres(nz, dx)
    profile = np.log((z + Z0) / Z0) / math.log((nz * dx + Z0) / Z0)
    u = np.broadcast_to(profile, (nx, ny, nz)).astype(np.float64).copy()
    height = np.where(occupancy.any(axis=2), nz - np.argmax(occupancy[:, :, ::-1], axis=2), 0) * dx
    # Shadow: the height of the tallest building upstream, decaying over ~ 5 building heights downstream.
    shadow = np.zeros((nx, ny))
    for i in range(1, nx):
        shadow[i] = np.maximum(shadow[i - 1] * math.exp(-dx / (5.0 * max(height.max(), dx))), height[i - 1])
    depth = np.clip(1.0 - z[None, None, :] / np.maximum(shadow[:, :, None] * 1.5, 1e-6), 0.0, 1.0)
    u *= 1.0 - 0.8 * depth
    front = np.gradient(height, dx, axis=0)
    w = 0.3 * np.clip(-front, -1, 1)[:, :, None] * np.exp(-z[None, None, :] / max(height.max(), dx))
    v = 0.2 * np.gradient(shadow, dx, axis=1)[:, :, None] * np.exp(-z[None, None, :] / max(height.max(), dx))
    shear = np.abs(np.gradient(u, dx, axis=2))
    k = 1e-4 + 0.02 * depth + 0.5 * shear * dx
    fields = np.stack([u * speed, v * speed, w * speed, k * speed**2]).astype(np.float32)
    fields[:, occupancy] = 0.0
    return fields


def write_synthetic_dataset(
    directory: str | os.PathLike[str],
    n_geometries: int = 6,
    speeds: Sequence[float] = (2.0, 5.0),
    grid: Sequence[int] = (16, 16, 8),
    dx: float = 4.0,
    wind_from_deg: Sequence[float] = (270.0,),
    seed: int = 0,
    samples_per_shard: int = 2,
    noise: float = 0.0,
    unconverged_every: int = 0,
) -> list[Path]:
    """Write ``n_geometries`` x ``len(speeds)`` synthetic samples as shards in ``directory``.

    Sample ``j`` of geometry ``g`` blows from ``wind_from_deg[(g + j) % len(wind_from_deg)]``;
    ``geometry_id`` is ``geom-<g>``. Returns the shard paths.

    ``noise`` 0 writes the fields as exact (zero standard errors). Above 0 the fields are those of a
    time average of finite length, with errors where a real one has them, in the turbulence: the
    standard error of u, v and w is ``noise * sqrt(2 k / 3)`` (the fluctuation's rms times ``noise``, the
    inverse square root of the independent samples averaged) and that of k is ``2 * noise * k`` (a
    variance converges more slowly than a mean). The written fields carry one draw of these errors
    (k kept >= 0), and ``sampling_error`` and ``converged = 1`` say so. With ``unconverged_every = n``,
    every n-th sample averaged too briefly: 4 times the errors, flagged ``converged = 0``. The same
    ``seed`` gives the same geometries and noise-free fields whatever ``noise`` is.
    """
    rng = np.random.default_rng(seed)
    noise_rng = np.random.default_rng([seed, 1])
    samples: list[Sample] = []
    for g in range(n_geometries):
        occ = box_occupancy(grid, rng)
        world = Scene(occ, dx=dx)
        for j, speed in enumerate(speeds):
            wfrom = float(wind_from_deg[(g + j) % len(wind_from_deg)])
            model = to_model_frame(world, wfrom)
            fields = fields_to_world(model_frame_flow(model.occupancy, dx, float(speed)), model)
            fields[:, occ] = 0.0
            fields[3] = np.maximum(fields[3], 0.0)
            errors = exact_error_attrs()
            stderr = np.zeros_like(fields)
            if noise > 0:
                fluid = ~occ
                short = unconverged_every > 0 and len(samples) % unconverged_every == unconverged_every - 1
                level = noise * (4.0 if short else 1.0)
                sigma = np.sqrt(2.0 * np.maximum(fields[3], 0.0) / 3.0)
                stderr = np.stack([level * sigma] * 3 + [2.0 * level * fields[3]]).astype(np.float32)
                stderr[:, occ] = 0.0
                fields = (fields + stderr * noise_rng.standard_normal(fields.shape)).astype(np.float32)
                fields[:, occ] = 0.0
                fields[3] = np.maximum(fields[3], 0.0)
                rel = np.linalg.norm(stderr[:, fluid], axis=1) / np.maximum(np.linalg.norm(fields[:, fluid], axis=1), 1e-12)
                errors = dict(errors, sampling_error=[float(v) for v in rel], converged=0 if short else 1,
                              averaging={"mode": "synthetic", "noise": level})
            attrs = sample_attrs(speed=float(speed), wind_from_deg=wfrom, dx=dx, grid=list(grid),
                                 origin=[0.0, 0.0, 0.0], geometry_source={"kind": "synthetic", "seed": seed},
                                 geometry_id=f"geom-{g}", engine="synthetic", engine_version="0",
                                 schedule={"steps": 0}, seed=seed, wall_time_s=0.0, verdict="stable",
                                 **errors)
            samples.append(Sample(f"g{g:03d}-s{j:02d}", signed_distance(occ, dx), occ, fields, attrs,
                                  stderr=stderr))
    directory = Path(directory)
    paths = []
    for n, start in enumerate(range(0, len(samples), samples_per_shard)):
        paths.append(write_shard(directory / f"shard-{n:04d}.h5", samples[start:start + samples_per_shard]))
    return paths
