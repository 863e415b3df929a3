"""The city surrogate against CFD at the tile size ``plan.py`` plans on (256 x 256 x 32 at 4 m), in one process.

    python bench/city_tile.py /path/to/cfd/*/flow.h5                                   # data/models/surrogate_city.pt
    python bench/city_tile.py flows/ --inference whole windows --json out.json         # both ways to predict
    python bench/city_tile.py flow.h5 --cfd-steps 200                                  # and time the CFD here too

Each flow shard (schema v1 or v2; e.g. from ``python simulate.py scenario=helsinki speed=5 wind_from_deg=225
cfd.engine.options.threads=1`` with the schedule of the CFD to judge against) carries its buildings, spacing,
origin and wind in the world frame. For every sample the surrogate predicts the wind over the same scene
(:meth:`Surrogate.predict`: rotation into the wind, network, rotation back), once per ``--inference`` way:
``whole`` (the whole grid through the network at once, as before windows existed) and ``windows`` (grids
larger than the training grid window by window, the checkpoint's default when it records its training
grid); both keep the signed distance in the training range when the checkpoint records it. Scores:

- **errors** as training scores them (:func:`windplan.model.metrics.normalised_l2`: per-sample
  ``||cfd - pred|| / ||cfd||`` over the fluid, physical units, overall and per channel, u along and v across
  the wind), beside the CFD's own **noise floor** (schema v2: ``||se|| / ||cfd||``, the error of the exact
  mean flow against this CFD) and a baseline that needs no model: the undisturbed log-law inflow (``--z0``,
  ``--z-ref``, the city scenarios' values) everywhere, with its Richards & Hoxey k, 0 in the buildings;
- **the open upstream**: at the height ``--level`` [m], in the cells with no building within ``--upstream``
  [m] upstream along the wind, the along-wind speed against the inlet's log law (mean and mean absolute
  relative error), for the surrogate and for the CFD itself;
- **periodic artefacts**: the amplitude spectrum of u across the wind, over the rows of that level with no
  building upstream at all, at the network's stride (``2^(depth-1)`` cells) over the median of its
  neighbouring frequencies (1: no peak), surrogate and CFD;
- **k's pattern**: mean k in the open upstream cells and among the buildings (fluid cells with a building
  within ``--upstream`` upstream), surrogate and CFD;
- **speed**: the surrogate's predict time here (after a warm-up) against the CFD's wall time recorded in the
  shard, and, with ``--cfd-steps``, against the CFD re-timed in this process: the set-up, ``--cfd-steps``
  lbmpy steps on the same scene and wind (``--cfd-threads``, 1 as the campaigns run) scaled to the steps the
  shard's schedule records.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from windplan.checks import ArgumentParser, argument

REPO = Path(__file__).resolve().parents[1]


def inflow_baseline(occupancy: np.ndarray, dx: float, speed: float, wind_from_deg: float, z0: float,
                    z_ref: float) -> np.ndarray:
    """``(4, nx, ny, nz)``: the log-law inflow everywhere, world frame, 0 in solid cells."""
    from windplan.cfd.inflow import Inflow
    from windplan.conventions import cell_centres

    inflow = Inflow(speed, wind_from_deg, z0=z0, z_ref=z_ref)
    z = cell_centres(occupancy.shape[2], dx)
    u, k = inflow.velocity(z), inflow.tke(z)
    # Where the wind blows *to*: from 270 deg (west) along +x.
    to = math.radians(wind_from_deg + 180.0)
    fields = np.zeros((4, *occupancy.shape), dtype=np.float32)
    fields[0] = u * math.sin(to)
    fields[1] = u * math.cos(to)
    fields[3] = k
    fields[:, occupancy] = 0.0
    return fields


def along_wind(fields: np.ndarray, wind_from_deg: float) -> np.ndarray:
    """World-frame ``(4, ...)`` u, v, w, k with (u, v) turned cell by cell into the wind's axes (along, across to
    the left): the channels mean what they mean in the model frame, with no resampling of the grid."""
    to = math.radians(wind_from_deg + 180.0)
    dx_, dy_ = math.sin(to), math.cos(to)
    out = np.array(fields, dtype=np.float32, copy=True)
    out[0] = fields[0] * dx_ + fields[1] * dy_
    out[1] = -fields[0] * dy_ + fields[1] * dx_
    return out


def noise_floor(fields: np.ndarray, stderr: np.ndarray, occupancy: np.ndarray, channels: list[str],
                wind_from_deg: float) -> dict[str, float]:
    """:func:`errors` of the exact mean flow against this CFD: the standard errors (world frame, u and v
    independent) as a perturbation of ``fields``, turned into the wind's axes as variances add (along:
    sqrt(se_u^2 sin^2 + se_v^2 cos^2), across likewise), so that each channel's floor is its own and the
    overall one is ||se|| / ||cfd||."""
    to = math.radians(wind_from_deg + 180.0)
    s2, c2 = math.sin(to) ** 2, math.cos(to) ** 2
    se = np.array(stderr, dtype=np.float32) * ~occupancy
    along = np.sqrt(se[0] ** 2 * s2 + se[1] ** 2 * c2)
    across = np.sqrt(se[0] ** 2 * c2 + se[1] ** 2 * s2)
    # back into the world frame so that errors() turns it into (along, across) again
    se[0] = along * math.sin(to) - across * math.cos(to)
    se[1] = along * math.cos(to) + across * math.sin(to)
    return errors(fields + se, fields, occupancy, channels, wind_from_deg)


def errors(pred: np.ndarray, target: np.ndarray, occupancy: np.ndarray, channels: list[str],
           wind_from_deg: float) -> dict[str, float]:
    """Normalised L2 over fluid cells, overall (``nl2``) and per channel (``nl2_<c>``, u along and v across the
    wind), as ``val/nl2`` is logged."""
    import torch

    from windplan.model.metrics import nl2_values

    p = torch.from_numpy(along_wind(pred, wind_from_deg)[None])
    t = torch.from_numpy(along_wind(target, wind_from_deg)[None])
    fluid = torch.from_numpy(~occupancy)[None, None].float()
    return nl2_values(p, t, fluid, channels)


def upstream_open(occupancy: np.ndarray, cells: int) -> np.ndarray:
    """``(nx, ny)`` bool of a model-frame occupancy: no building in the column itself nor in the ``cells``
    columns upstream (towards x = 0)."""
    column = occupancy.any(axis=2)
    seen = np.concatenate([np.zeros((1, column.shape[1])), np.cumsum(column, axis=0)])
    lo = np.maximum(np.arange(column.shape[0]) - cells, 0)
    return (seen[np.arange(column.shape[0]) + 1] - seen[lo]) == 0


def stride_peak(rows: np.ndarray, period: int) -> tuple[float, float]:
    """``(ratio, amplitude)`` of the period-``period`` component of ``rows`` ``(n, m)`` along their second axis:
    its mean amplitude over the median of the frequencies 2 to 6 bins beside it, and the amplitude itself."""
    a = rows - rows.mean(axis=1, keepdims=True)
    spectrum = np.abs(np.fft.rfft(a, axis=1)).mean(axis=0)
    i = a.shape[1] // period
    if a.shape[1] % period or i < 3 or i + 3 > len(spectrum):
        return float("nan"), float("nan")
    beside = np.r_[spectrum[max(1, i - 6):i - 1], spectrum[i + 2:i + 7]]
    return float(spectrum[i] / max(np.median(beside), 1e-12)), float(2 * spectrum[i] / a.shape[1])


def open_terrain(pred: np.ndarray, cfd: np.ndarray, model_scene: Any, wind_from_deg: float, speed: float, z0: float,
                 z_ref: float, level_m: float, upstream_m: float, stride: int) -> dict[str, float]:
    """The open-upstream, periodic-artefact and k-pattern scores (see the module docstring) of world-frame
    ``pred`` and ``cfd`` ``(4, nx, ny, nz)``, computed in the model frame of ``model_scene``."""
    from windplan.cfd.inflow import Inflow
    from windplan.conventions import cell_centres
    from windplan.geometry.rotation import fields_to_model, model_cells_inside_world

    k = min(int(level_m / model_scene.dx), model_scene.shape[2] - 1)
    z = float(cell_centres(model_scene.shape[2], model_scene.dx)[k])
    u_log = float(Inflow(speed, wind_from_deg, z0=z0, z_ref=z_ref).velocity(np.array([z]))[0])
    free = upstream_open(model_scene.occupancy, round(upstream_m / model_scene.dx))
    inside = model_cells_inside_world(_world_of(model_scene), wind_from_deg)[:, :, k]
    fluid = ~model_scene.occupancy[:, :, k] & inside
    out: dict[str, float] = {"level_m": z, "u_log": u_log, "n_open": int((free & fluid).sum())}
    rows = np.where((free | ~inside).all(axis=1) & inside.all(axis=1))[0]
    for name, fields in (("surrogate", pred), ("cfd", cfd)):
        m = fields_to_model(fields, _world_of(model_scene), wind_from_deg)
        u = m[0][:, :, k]
        rel = u[free & fluid] / u_log - 1.0
        out[f"{name}_u_open"] = float(np.mean(rel)) if rel.size else float("nan")
        out[f"{name}_u_open_abs"] = float(np.mean(np.abs(rel))) if rel.size else float("nan")
        out[f"{name}_peak"], out[f"{name}_peak_amp"] = stride_peak(u[rows], stride) if len(rows) else (float("nan"),) * 2
        kk = m[3][:, :, k]
        out[f"{name}_k_open"] = float(kk[free & fluid].mean()) if (free & fluid).any() else float("nan")
        out[f"{name}_k_among"] = float(kk[~free & fluid].mean()) if (~free & fluid).any() else float("nan")
    return out


def _world_of(model_scene: Any) -> Any:
    from windplan.geometry import Scene

    return Scene(np.zeros(model_scene.shape, dtype=bool), dx=model_scene.dx, origin=model_scene.origin)


def cfd_time_here(scene: Any, speed: float, wind_from_deg: float, z0: float, z_ref: float, steps: int, threads: int,
                  schedule_steps: int) -> dict[str, float]:
    """The lbmpy CFD on ``scene`` timed in this process: set-up and ``steps`` steps, scaled to ``schedule_steps``."""
    from windplan.cfd import Inflow
    from windplan.cfd.lbmpy_engine import LbmpySolver

    solver = LbmpySolver(threads=threads)
    solver.kernels()  # compiled or loaded from the cache before timing the set-up
    t0 = time.perf_counter()
    sim = solver.prepare(scene, Inflow(speed, wind_from_deg, z0=z0, z_ref=z_ref))
    setup = time.perf_counter() - t0
    sim.run(10)  # warm-up: page faults, caches
    t0 = time.perf_counter()
    sim.run(steps)
    step = (time.perf_counter() - t0) / steps
    return {"cfd_setup_s": setup, "cfd_step_s": step, "cfd_projected_s": setup + schedule_steps * step,
            "cfd_mlups_here": float(np.prod(scene.shape)) / step / 1e6}


def evaluate(checkpoint: Path, flows: list[Path], z0: float, z_ref: float, inference: tuple[str, ...] = ("windows",),
             level_m: float = 14.0, upstream_m: float = 100.0, cfd_steps: int = 0,
             cfd_threads: int = 1) -> list[dict[str, Any]]:
    """One row per CFD sample and way of inference: errors, noise floor, open-terrain scores and times."""
    from windplan.cfd.shards import iter_samples, list_shards
    from windplan.geometry import Scene
    from windplan.geometry.rotation import to_model_frame
    from windplan.model import load_surrogate

    base = load_surrogate(checkpoint)
    ways = {"whole": base.with_inference(window=None), "windows": base}
    rows = []
    for path in flows:
        for shard in (list_shards(path) if path.is_dir() else [path]):
            for sample in iter_samples(shard):
                a = sample.attrs
                if not math.isclose(float(a["dx"]), base.dx, rel_tol=1e-6):
                    raise SystemExit(f"{shard}: the flow is at {a['dx']} m cells, the surrogate {checkpoint} at "
                                     f"{base.dx} m")
                scene = Scene(sample.occupancy, dx=float(a["dx"]), origin=tuple(a["origin"]), name=sample.sample_id)
                speed, wind_from = float(a["speed"]), float(a["wind_from_deg"])
                base_row = inflow_row = None
                schedule = a.get("schedule") or {}
                schedule = json.loads(schedule) if isinstance(schedule, str) else schedule  # stored as JSON text
                steps = int(schedule.get("total_steps") or schedule.get("steps") or 0)
                here = (cfd_time_here(scene, speed, wind_from, z0, z_ref, cfd_steps, cfd_threads, steps)
                        if cfd_steps > 0 and steps > 0 else {})
                base_row = inflow_baseline(sample.occupancy, scene.dx, speed, wind_from, z0, z_ref)
                inflow_row = errors(base_row, sample.fields, sample.occupancy, base.channels, wind_from)
                floor = (noise_floor(sample.fields, sample.stderr, sample.occupancy, base.channels, wind_from)
                         if sample.stderr is not None else None)
                for way in inference:
                    surrogate = ways[way]
                    surrogate.predict(scene, speed, wind_from)  # warm-up: oneDNN picks its kernels for this shape
                    t0 = time.perf_counter()
                    pred = surrogate.predict(scene, speed, wind_from)
                    seconds = time.perf_counter() - t0
                    rows.append({
                        "flow": str(shard), "sample": sample.sample_id, "geometry": a.get("geometry_id"),
                        "grid": "x".join(map(str, scene.shape)), "speed": speed, "wind_from_deg": wind_from,
                        "inference": way, "window": list(surrogate.window) if surrogate.window else None,
                        "surrogate": errors(pred, sample.fields, sample.occupancy, base.channels, wind_from),
                        "inflow": inflow_row, "noise_floor": floor,
                        "open": open_terrain(pred, sample.fields, to_model_frame(scene, wind_from), wind_from, speed,
                                             z0, z_ref, level_m, upstream_m, surrogate.net.multiple),
                        "predict_s": seconds, "cfd_wall_s": float(a.get("wall_time_s", float("nan"))),
                        "cfd_mlups": float(a.get("mlups", float("nan"))), "cfd_steps": steps,
                        "converged": int(a.get("converged", -1)), "schema_version": int(a.get("schema_version", 1)),
                        **here,
                    })
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: per sample and way of inference, the errors with the noise floor and the inflow baseline, then the
    open-terrain scores and the times."""
    keys = ["nl2", "nl2_u", "nl2_v", "nl2_w", "nl2_k"]
    def pct(v: float | None) -> str:
        return f"{100 * v:.1f} %" if v is not None and np.isfinite(v) else "n/a"

    lines = ["| flow | inference | wind | surrogate nl2 | u | v | w | k | noise floor nl2 (k) | inflow nl2 |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s, f = r["surrogate"], r["noise_floor"] or {}
        lines.append(f"| {r['geometry'] or r['sample']} ({r['grid']}) | {r['inference']} | {r['speed']:g} m/s from "
                     f"{r['wind_from_deg']:g}° | " + " | ".join(pct(s.get(k)) for k in keys)
                     + f" | {pct(f.get('nl2'))} ({pct(f.get('nl2_k'))}) | {pct(r['inflow']['nl2'])} |")
    for way in dict.fromkeys(r["inference"] for r in rows):
        mine = [r for r in rows if r["inference"] == way]
        mean = {k: float(np.nanmean([r["surrogate"][k] for r in mine])) for k in keys}
        floors = [r["noise_floor"]["nl2"] for r in mine if r["noise_floor"]]
        lines.append(f"| **mean of {len(mine)}** | {way} | | " + " | ".join(f"**{pct(mean[k])}**" for k in keys)
                     + f" | {pct(float(np.mean(floors)) if floors else None)} "
                       f"| {pct(float(np.nanmean([r['inflow']['nl2'] for r in mine])))} |")
    lines += ["", ("| flow | inference | open cells | u vs log law: surrogate (mean abs) | CFD (mean abs) | stride peak "
                   "surrogate (amplitude) | CFD | k open / among: surrogate | CFD |"), "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        o = r["open"]
        lines.append(f"| {r['geometry'] or r['sample']} | {r['inference']} | {o['n_open']} at {o['level_m']:g} m "
                     f"(log law {o['u_log']:.2f} m/s) | {100 * o['surrogate_u_open']:+.1f} % "
                     f"({100 * o['surrogate_u_open_abs']:.1f} %) | {100 * o['cfd_u_open']:+.1f} % "
                     f"({100 * o['cfd_u_open_abs']:.1f} %) | {o['surrogate_peak']:.2f} ({o['surrogate_peak_amp']:.3f} m/s) "
                     f"| {o['cfd_peak']:.2f} ({o['cfd_peak_amp']:.3f} m/s) | {o['surrogate_k_open']:.4f} / "
                     f"{o['surrogate_k_among']:.4f} | {o['cfd_k_open']:.4f} / {o['cfd_k_among']:.4f} |")
    lines += ["", "| flow | inference | predict [s] | CFD wall (shard) [s] | x faster | CFD steps | CFD here [s] | x faster |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        here = r.get("cfd_projected_s")
        lines.append(f"| {r['geometry'] or r['sample']} | {r['inference']} | {r['predict_s']:.2f} | {r['cfd_wall_s']:.0f} "
                     f"| {r['cfd_wall_s'] / r['predict_s']:.0f} | {r['cfd_steps']} | "
                     + (f"{here:.0f} | {here / r['predict_s']:.0f} |" if here else "not timed | |"))
    return "\n".join(lines)


def goals(rows: list[dict[str, Any]]) -> list[str]:
    """The issue's goals at the plan size, per way of inference (means over the samples)."""
    out = []
    for way in dict.fromkeys(r["inference"] for r in rows):
        mine = [r for r in rows if r["inference"] == way]
        def mean(get: Any, mine: list[dict[str, Any]] = mine) -> float:
            return float(np.nanmean([get(r) for r in mine]))

        nl2, k = mean(lambda r: r["surrogate"]["nl2"]), mean(lambda r: r["surrogate"]["nl2_k"])
        u_open = mean(lambda r: abs(r["open"]["surrogate_u_open"]))
        peak = mean(lambda r: r["open"]["surrogate_peak"])
        fast = min(r["cfd_wall_s"] / r["predict_s"] for r in mine)
        out.append(f"{way}: overall {100 * nl2:.1f} % (goal <= 10 %), k {100 * k:.1f} % (<= 40 %), open-upstream u "
                   f"{100 * u_open:.1f} % off the log law (<= 2 %), stride peak {peak:.2f} (no peak: <= 2), "
                   f">= {fast:.0f}x faster than the CFD's recorded wall time (>= 1000x)")
    return out


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("flows", nargs="+", type=Path, help="flow shards (flow.h5) or directories of shards")
    parser.add_argument("--checkpoint", type=Path, default=REPO / "data" / "models" / "surrogate_city.pt")
    parser.add_argument("--z0", type=argument(minimum=0, strict=True, unit="m"), default=0.5, help="roughness length of the inflow baseline [m]")
    parser.add_argument("--z-ref", type=argument(minimum=0, strict=True, unit="m"), default=10.0, help="reference height of the inflow baseline [m]")
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument("--inference", nargs="+", choices=("whole", "windows"), default=["windows"],
                        help="ways to predict, each scored (default windows: the checkpoint's own)")
    parser.add_argument("--level", type=float, default=14.0, help="height of the open-terrain scores [m] (default 14)")
    parser.add_argument("--upstream", type=float, default=100.0,
                        help="open terrain: no building this far upstream [m] (default 100)")
    parser.add_argument("--cfd-steps", type=int, default=0, help="time this many lbmpy steps here (0: do not)")
    parser.add_argument("--cfd-threads", type=int, default=1, help="lbmpy threads for --cfd-steps (default 1)")
    args = parser.parse_args()
    if not args.checkpoint.is_file():
        sys.exit(f"error: no checkpoint at {args.checkpoint}: pass --checkpoint=<4 m surrogate>")
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    print(f"load average before: {os.getloadavg()[0]:.2f}; checkpoint {args.checkpoint}")
    rows = evaluate(args.checkpoint, args.flows, args.z0, args.z_ref, tuple(args.inference), args.level, args.upstream,
                    args.cfd_steps, args.cfd_threads)
    if not rows:
        sys.exit("error: no samples in the given flows")
    print(table(rows))
    print("\n" + "\n".join(goals(rows)))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
