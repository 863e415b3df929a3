"""Dataset campaigns: geometries x random speeds x random directions -> HDF5 shards, resumable.

Sample ids and their random draws are a pure function of ``(campaign seed, geometry id,
index)``, so a campaign planned twice is the same campaign, and adding geometries or
samples never changes the ones already planned. A campaign directory holds:

* ``shard-*.h5``: accepted samples (:mod:`windplan.cfd.shards`), written atomically a few at a time;
* ``rejected.jsonl``: one JSON line per physically unstable run (sample id, reason, diagnostics).

Resume reads both and skips every sample already in a shard or already rejected, so a
killed campaign restarted with the same arguments does no finished work twice and never
writes a sample twice. Samples computed but not yet flushed to a shard when the process
dies are recomputed (Ctrl-C and engine failures flush them first). An engine failure
(:class:`~windplan.cfd.errors.EngineFailure`) stops the campaign and is never a rejection:
the sample runs again on the next resume. Parallel jobs split the plan with
``part``/``parts`` (sample ``i`` belongs to part ``i % parts``), so they never overlap.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.inflow import Inflow
from windplan.cfd.schedule import Schedule
from windplan.cfd.shards import Sample, list_shards, sample_attrs, sample_ids, write_shard
from windplan.cfd.solver import FlowResult, Solver
from windplan.conventions import FIELD_CHANNELS
from windplan.geometry.scene import Scene

log = logging.getLogger(__name__)

REJECTED_LOG = "rejected.jsonl"


@dataclass(frozen=True)
class SampleSpec:
    """One planned simulation: which geometry, which wind, which seed."""

    sample_id: str
    geometry_id: str
    speed: float
    wind_from_deg: float
    seed: int


def plan_samples(
    geometry_ids: Sequence[str],
    per_geometry: int | Mapping[str, int],
    seed: int,
    speed_range: tuple[float, float] = (0.0, 6.5),
    fixed_direction: Mapping[str, float] | None = None,
) -> list[SampleSpec]:
    """Plan ``per_geometry`` samples for each geometry, with speeds and directions drawn uniformly.

    Parameters
    ----------
    geometry_ids
        Unique geometry names (characters ``[A-Za-z0-9_.@,+=-]``; they become HDF5 group names).
    per_geometry
        Samples per geometry: one number for all, or geometry id -> number.
    seed
        Campaign seed; each sample's draws come from ``(seed, crc32(geometry_id), index)``.
    speed_range
        Incident speeds [m/s] are uniform in ``[lo, hi]`` (the paper: 0 to 6.5 m/s).
    fixed_direction
        Geometry id -> wind direction [deg] for geometries whose wind cannot turn (a wind
        tunnel blows from 270); others draw directions uniformly in [0, 360).
    """
    counts = {gid: per_geometry.get(gid) if isinstance(per_geometry, Mapping) else per_geometry for gid in geometry_ids}
    for gid, n in counts.items():
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise CfdError(f"per_geometry must be an integer >= 1, got {n!r} for {gid!r}")
    lo, hi = (float(v) for v in speed_range)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or hi < lo:
        raise CfdError(f"speed_range must satisfy 0 <= lo <= hi, got {speed_range}")
    if len(set(geometry_ids)) != len(geometry_ids):
        raise CfdError("geometry ids must be unique")
    fixed = dict(fixed_direction or {})
    out = []
    for gid in geometry_ids:
        if not gid or any(not (c.isalnum() or c in "_.@,+=-") for c in gid):
            raise CfdError(f"geometry id {gid!r} may hold only letters, digits and _.@,+=-")
        for k in range(counts[gid]):
            rng = np.random.default_rng([seed, zlib.crc32(gid.encode()), k])
            speed = round(float(rng.uniform(lo, hi)), 3)
            direction = round(float(rng.uniform(0.0, 360.0)), 2)
            if gid in fixed:
                direction = float(fixed[gid])
            sample_seed = int(rng.integers(0, 2**31 - 1))
            out.append(SampleSpec(f"{gid}-{k:03d}", gid, speed, direction, sample_seed))
    return out


@dataclass
class CampaignSummary:
    """What one call of :func:`run_campaign` did."""

    planned: int = 0
    already_done: int = 0
    already_rejected: int = 0
    accepted: int = 0
    rejected: int = 0
    shards: list[str] = field(default_factory=list)
    rejections: dict[str, str] = field(default_factory=dict)
    wall_time_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def finished_ids(directory: str | Path) -> tuple[set[str], set[str]]:
    """Sample ids already in the shards of ``directory``, and those already rejected."""
    directory = Path(directory)
    done: set[str] = set()
    for shard in list_shards(directory):
        done.update(sample_ids(shard))
    rejected: set[str] = set()
    log_path = directory / REJECTED_LOG
    if log_path.exists():
        for line in log_path.read_text().splitlines():
            if line.strip():
                try:
                    rejected.add(json.loads(line)["sample_id"])
                except (json.JSONDecodeError, KeyError):
                    log.warning("ignoring a malformed line in %s: %r", log_path, line[:80])
    return done, rejected


def sample_from_result(sample_id: str, geometry_id: str, result: FlowResult, seed: int,
                       engine_version: str = "") -> Sample:
    """A stable :class:`FlowResult` as a shard :class:`Sample`, with its metadata (:data:`SAMPLE_ATTRS`)."""
    scene, diag, averaging = result.scene, result.diagnostics, result.averaging
    if averaging is None or result.stderr is None:
        raise CfdError(f"sample {sample_id!r}: the result carries no sampling error (an unstable run is never a sample)")
    errors = averaging.relative_error
    attrs = sample_attrs(
        speed=result.inflow.speed, wind_from_deg=result.inflow.wind_from_deg, dx=scene.dx, grid=list(scene.shape),
        origin=list(scene.origin), geometry_source=scene.source, geometry_id=geometry_id, engine=diag.engine,
        engine_version=engine_version, schedule=result.schedule.summary(), seed=int(seed),
        wall_time_s=round(diag.wall_time_s + diag.setup_time_s, 3), verdict=diag.verdict,
        mlups=round(diag.mlups, 2), density_drift=diag.density_drift,
        sampling_error=[float(errors[c]) for c in FIELD_CHANNELS],
        converged={True: 1, False: 0, None: -1}[averaging.converged],
        startup_flow_throughs=round(averaging.startup_flow_throughs, 4),
        averaging_flow_throughs=round(averaging.averaging_flow_throughs, 4),
        averaging=averaging.as_dict(), inflow=result.inflow.summary(),
    )
    return Sample(sample_id, scene.sdf(), scene.occupancy, result.fields, attrs, stderr=result.stderr)


def rejection_reason(result: FlowResult) -> str | None:
    """Why ``result`` never enters a shard: unstable, or unconverged at the cap when the schedule says reject."""
    if not result.stable:
        return result.diagnostics.reason
    averaging, conv = result.averaging, result.schedule.converge
    if conv is not None and conv.on_unconverged == "reject" and averaging is not None and averaging.converged is False:
        return averaging.reason
    return None


def _progress(items: Sequence[Any], enabled: bool) -> Iterable[Any]:
    if not enabled:
        return items
    try:
        from tqdm import tqdm
    except ImportError:
        return items
    return tqdm(items, desc="simulate", unit="sample")


def run_campaign(
    samples: Sequence[SampleSpec],
    scene_for: Callable[[str], Scene],
    solver: Solver,
    schedule: Schedule,
    out_dir: str | Path,
    inflow_options: Mapping[str, Any] | None = None,
    shard_size: int = 8,
    flow_dtype: str = "float32",
    part: int = 0,
    parts: int = 1,
    progress: bool = True,
    engine_version: str = "",
) -> CampaignSummary:
    """Simulate the planned samples of this part that are not finished yet, and shard them.

    Parameters
    ----------
    samples
        The whole plan (:func:`plan_samples`); this call takes those with ``index % parts == part``.
    scene_for
        Geometry id -> world-frame :class:`Scene` (called once per geometry in a row).
    solver
        A CFD engine (:func:`windplan.cfd.engines.make_solver`).
    schedule
        Time-step schedule of every run.
    out_dir
        Campaign directory (shards and the rejection log).
    inflow_options
        Extra :class:`Inflow` fields (``z0``, ``z_ref``, ``lattice_speed_top``...).
    shard_size
        Accepted samples per shard.
    flow_dtype
        ``float32`` or ``float16`` for u, v, w, k in the shards.
    """
    if not 0 <= part < parts:
        raise CfdError(f"part must satisfy 0 <= part < parts, got part={part}, parts={parts}")
    if shard_size < 1:
        raise CfdError(f"shard_size must be >= 1, got {shard_size}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    mine = [s for i, s in enumerate(samples) if i % parts == part]
    done, rejected = finished_ids(out)
    todo = [s for s in mine if s.sample_id not in done and s.sample_id not in rejected]
    summary = CampaignSummary(planned=len(mine), already_done=sum(s.sample_id in done for s in mine),
                              already_rejected=sum(s.sample_id in rejected for s in mine))
    log.info("campaign part %d/%d: %d planned, %d done, %d rejected before, %d to run", part, parts,
             summary.planned, summary.already_done, summary.already_rejected, len(todo))
    buffer: list[Sample] = []

    def flush() -> None:
        if buffer:
            path = write_shard(out / f"shard-p{part:03d}-{buffer[0].sample_id}.h5", buffer, flow_dtype=flow_dtype)
            summary.shards.append(path.name)
            buffer.clear()

    scene_cache: dict[str, Scene] = {}
    with _terminate_as_interrupt():
        try:
            for spec in _progress(todo, progress):
                if spec.geometry_id not in scene_cache:
                    scene_cache.clear()
                    scene_cache[spec.geometry_id] = scene_for(spec.geometry_id)
                scene = scene_cache[spec.geometry_id]
                inflow = Inflow(speed=spec.speed, wind_from_deg=spec.wind_from_deg, **dict(inflow_options or {}))
                result = solver.solve(scene, inflow, schedule, seed=spec.seed)
                diag = result.diagnostics
                reason = rejection_reason(result)
                if reason is not None:
                    summary.rejected += 1
                    summary.rejections[spec.sample_id] = reason
                    log.warning("rejected %s: %s", spec.sample_id, reason)
                    with open(out / REJECTED_LOG, "a") as fh:
                        fh.write(json.dumps({"sample_id": spec.sample_id, "reason": reason,
                                             "spec": asdict(spec), "diagnostics": diag.as_dict()}, default=str) + "\n")
                    continue
                if result.averaging is not None and result.averaging.converged is False:
                    log.warning("kept %s unconverged (flagged): %s", spec.sample_id, result.averaging.reason)
                buffer.append(sample_from_result(spec.sample_id, spec.geometry_id, result, spec.seed, engine_version))
                summary.accepted += 1
                if len(buffer) >= shard_size:
                    flush()
        except BaseException as exc:
            # Ctrl-C, or an engine failure (EngineFailure: a bug, out of memory): keep what is finished, then
            # stop loudly. The failed sample is not recorded anywhere, so the next resume runs it again.
            why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"stopped by {type(exc).__name__}"
            log.warning("%s: writing the %d finished samples before stopping", why, len(buffer))
            flush()
            raise
    flush()
    summary.wall_time_s = round(time.perf_counter() - t_start, 2)
    return summary


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM (what a batch scheduler or ``kill`` sends before killing) acts like Ctrl-C while a campaign
    runs, so that finished samples are flushed; the previous handler comes back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

