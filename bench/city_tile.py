"""The city surrogate against CFD at the tile size ``plan.py`` plans on (256 x 256 x 32 at 4 m).

    python bench/city_tile.py /path/to/cfd/*/flow.h5                                   # data/models/surrogate_city.pt
    python bench/city_tile.py --checkpoint run/checkpoints/best.ckpt flows/ --json out.json

Each flow shard (from ``python simulate.py scenario=helsinki speed=5 wind_from_deg=225
'schedule.flow_throughs=[4,2,0.02]' cfd.engine.options.threads=1``) carries its buildings, spacing,
origin and wind. For every sample the surrogate predicts the wind over the same world-frame scene
(:meth:`Surrogate.predict`: rotation into the wind, network, rotation back), and the prediction is
scored as training scores it (:func:`windplan.model.metrics.normalised_l2`: per-sample
``||cfd - pred|| / ||cfd||`` over the fluid cells, in physical units, overall and per channel,
u along and v across the wind as in the model frame).
Beside it, a baseline that needs no model: the undisturbed log-law inflow (``--z0``, ``--z-ref``,
the city scenarios' values by default) everywhere, blowing from the sample's direction, with its
Richards & Hoxey k, zero in the buildings. The CFD's own wall time and MLUPS come from the shard.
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


def evaluate(checkpoint: Path, flows: list[Path], z0: float, z_ref: float) -> list[dict[str, Any]]:
    """One row per CFD sample: the surrogate's and the inflow baseline's errors, and both times."""
    from windplan.cfd.shards import iter_samples, list_shards
    from windplan.geometry import Scene
    from windplan.model import load_surrogate

    surrogate = load_surrogate(checkpoint)
    rows = []
    for path in flows:
        for shard in (list_shards(path) if path.is_dir() else [path]):
            for sample in iter_samples(shard):
                a = sample.attrs
                if not math.isclose(float(a["dx"]), surrogate.dx, rel_tol=1e-6):
                    raise SystemExit(f"{shard}: the flow is at {a['dx']} m cells, the surrogate {checkpoint} at "
                                     f"{surrogate.dx} m")
                scene = Scene(sample.occupancy, dx=float(a["dx"]), origin=tuple(a["origin"]), name=sample.sample_id)
                speed, wind_from = float(a["speed"]), float(a["wind_from_deg"])
                surrogate.predict(scene, speed, wind_from)  # warm-up: oneDNN picks its kernels for this shape
                t0 = time.perf_counter()
                pred = surrogate.predict(scene, speed, wind_from)
                seconds = time.perf_counter() - t0
                base = inflow_baseline(sample.occupancy, scene.dx, speed, wind_from, z0, z_ref)
                schedule = a.get("schedule") or {}
                schedule = json.loads(schedule) if isinstance(schedule, str) else schedule  # stored as JSON text
                rows.append({
                    "flow": str(shard), "sample": sample.sample_id, "geometry": a.get("geometry_id"),
                    "grid": "x".join(map(str, scene.shape)), "speed": speed, "wind_from_deg": wind_from,
                    "surrogate": errors(pred, sample.fields, sample.occupancy, surrogate.channels, wind_from),
                    "inflow": errors(base, sample.fields, sample.occupancy, surrogate.channels, wind_from),
                    "predict_s": seconds, "cfd_wall_s": float(a.get("wall_time_s", float("nan"))),
                    "cfd_mlups": float(a.get("mlups", float("nan"))), "cfd_steps": schedule.get("steps"),
                })
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Markdown: per sample and the mean, the surrogate's errors with the inflow baseline's overall error."""
    keys = ["nl2", "nl2_u", "nl2_v", "nl2_w", "nl2_k"]
    lines = ["| flow | grid | wind | surrogate nl2 | u | v | w | k | inflow nl2 | predict [s] | CFD [s] | CFD MLUPS |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["surrogate"]
        lines.append(f"| {r['geometry'] or r['sample']} | {r['grid']} | {r['speed']:g} m/s from {r['wind_from_deg']:g}° | "
                     + " | ".join(f"{100 * s.get(k, float('nan')):.1f} %" for k in keys)
                     + f" | {100 * r['inflow']['nl2']:.1f} % | {r['predict_s']:.2f} | {r['cfd_wall_s']:.0f} "
                       f"| {r['cfd_mlups']:.1f} |")
    if rows:
        mean = {k: float(np.nanmean([r["surrogate"][k] for r in rows])) for k in keys}
        base = float(np.nanmean([r["inflow"]["nl2"] for r in rows]))
        lines.append(f"| **mean of {len(rows)}** | | | " + " | ".join(f"**{100 * mean[k]:.1f} %**" for k in keys)
                     + f" | {100 * base:.1f} % | {np.mean([r['predict_s'] for r in rows]):.2f} "
                       f"| {np.mean([r['cfd_wall_s'] for r in rows]):.0f} | |")
    return "\n".join(lines)


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("flows", nargs="+", type=Path, help="flow shards (flow.h5) or directories of shards")
    parser.add_argument("--checkpoint", type=Path, default=REPO / "data" / "models" / "surrogate_city.pt")
    parser.add_argument("--z0", type=argument(minimum=0, strict=True, unit="m"), default=0.5, help="roughness length of the inflow baseline [m]")
    parser.add_argument("--z-ref", type=argument(minimum=0, strict=True, unit="m"), default=10.0, help="reference height of the inflow baseline [m]")
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if not args.checkpoint.is_file():
        sys.exit(f"error: no checkpoint at {args.checkpoint}: pass --checkpoint=<4 m surrogate>")
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    print(f"load average before: {os.getloadavg()[0]:.2f}; checkpoint {args.checkpoint}")
    rows = evaluate(args.checkpoint, args.flows, args.z0, args.z_ref)
    if not rows:
        sys.exit("error: no samples in the given flows")
    print(table(rows))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
