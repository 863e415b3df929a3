"""How converged are the CFD statistics? The recorded sampling errors of a dataset, and runs twice as long.

    python bench/convergence.py dataset datasets/dataset-v3          # distribution of the recorded errors
    python bench/convergence.py twice                                # 5 tunnel + 5 city scenes (~1 h, one core)
    python bench/convergence.py twice --scales tunnel --json out.json

``dataset``: reads every sample's attributes (no arrays) and prints, per scale (grid spacing), the
distribution of the relative sampling errors ``||se|| / ||mean||`` over the fluid per channel
(median, 90th percentile, maximum), how many samples met their targets (``converged``), and
start-up and averaging lengths in flow-throughs.

``twice``: for each scene (procedural families and, at city scale, the densest 120 m tile of each
OpenStreetMap extract), wind 4 m/s from 270 deg (no rotation), the dataset's converge schedule
(``--target-u``, ``--target-k``, ``--cap``) gives run A. The same simulation then goes on for as
long again, and B is the average over both windows: a run twice as long. Printed per scene and
channel: the normalised L2 difference A vs B over the fluid, beside A's recorded sampling error
(for independent windows ``||A - B|| = ||A - A'|| / 2`` should be about that error over sqrt 2,
which checks the error estimate itself). The goal: B differs from A by <= 15 % in k and <= 1 % in u.
"""

from __future__ import annotations

import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from windplan.checks import ArgumentParser, argument
from windplan.conventions import FIELD_CHANNELS

REPO = Path(__file__).resolve().parents[1]
TUNNEL_SCENES = ("towers-tunnel-s3", "blocks-tunnel-s7", "canyons-tunnel-s2", "courtyards-tunnel-s1",
                 "cylinders-tunnel-s4")
CITY_SCENES = ("mixed-city-s5", "towers-city-s3", "blocks-city-s7", "osm:helsinki_centre", "osm:kotka")
SCALES = {"tunnel": {"z0": 0.002, "z_ref": 1.0, "turbulence": "tunnel"},
          "city": {"z0": 0.5, "z_ref": 10.0, "turbulence": "en1991"}}


def dataset_report(directory: Path) -> dict:
    import h5py

    from windplan.cfd.shards import check_header, list_shards

    rows: dict[float, list[dict]] = defaultdict(list)
    shards = list_shards(directory)
    if not shards:
        sys.exit(f"error: no shards in {directory}")
    for path in shards:
        with h5py.File(path, "r") as f:
            check_header(f, path)
            for sid, g in f["samples"].items():
                a = g.attrs
                if "sampling_error" not in a:
                    continue  # schema version 1: no errors recorded
                rows[float(a["dx"])].append({"id": sid, "error": np.asarray(a["sampling_error"], float),
                                             "converged": int(a["converged"]),
                                             "startup": float(a["startup_flow_throughs"]),
                                             "averaging": float(a["averaging_flow_throughs"])})
    out = {}
    for dx, samples in sorted(rows.items()):
        errors = np.stack([s["error"] for s in samples])
        scale = {"n": len(samples), "converged": sum(s["converged"] == 1 for s in samples),
                 "unconverged": sum(s["converged"] == 0 for s in samples),
                 "startup_ft": np.percentile([s["startup"] for s in samples], [50, 90, 100]).round(2).tolist(),
                 "averaging_ft": np.percentile([s["averaging"] for s in samples], [50, 90, 100]).round(2).tolist()}
        for i, c in enumerate(FIELD_CHANNELS):
            scale[c] = np.percentile(errors[:, i], [50, 90, 100]).round(4).tolist()
        worst = int(np.argmax(errors[:, 3]))
        scale["worst_k"] = samples[worst]["id"]
        out[f"{dx:g}"] = scale
        print(f"dx = {dx:g} m: {scale['n']} samples, {scale['converged']} met their targets, "
              f"{scale['unconverged']} flagged unconverged; start-up median/p90/max {scale['startup_ft']} FT, "
              f"averaging {scale['averaging_ft']} FT")
        for c in FIELD_CHANNELS:
            med, p90, mx = scale[c]
            print(f"   {c}: median {med:.2%}  p90 {p90:.2%}  max {mx:.2%}")
        print(f"   largest k error: {scale['worst_k']}")
    return out


def _scene(name: str):
    from windplan.geometry.procedural import parse_geometry_id, procedural_scene

    if name.startswith("osm:"):
        from windplan.geometry.tiles import load_tile

        extract = name.split(":", 1)[1]
        return load_tile(REPO / "data" / "osm" / f"{extract}.osm.pbf", footprint=120.0, dx=4.0, shape=(64, 64, 32),
                         wind_from_deg=270.0, name=f"{extract}-densest-120m", clip=True), "city"
    family, seed, scale = parse_geometry_id(name)
    return procedural_scene(family, seed, scale), scale


def twice(name: str, cap: float, target_u: float, target_k: float, seed: int) -> dict:
    from windplan.cfd import Inflow, Schedule, flow_through_steps, make_solver
    from windplan.cfd.solver import Diagnostics, run_schedule

    scene, scale = _scene(name)
    inflow = Inflow(4.0, wind_from_deg=270.0, **SCALES[scale])
    solver = make_solver("lbmpy", threads=1, floor="log_law")
    model = solver.model_scene(scene, inflow)
    units = inflow.lattice_units(scene.dx, scene.extent[2])
    per = flow_through_steps(scene.extent[0], inflow.speed, units)
    schedule = Schedule.from_flow_throughs(cap, 1.0, 0.02, per, converge={"targets": {"u": target_u, "k": target_k}})
    t0 = time.perf_counter()
    sim = solver.prepare_model(model, inflow, seed)
    a = run_schedule(sim, model, scene, inflow, schedule, Diagnostics("lbmpy"), t0)
    if not a.stable:
        return {"scene": name, "error": a.diagnostics.reason}
    avg = a.averaging
    # The second window: as long again, sampled as the first (the run's own accumulators restart at each pop).
    sim.pop_sums()
    end = sim.step + avg.averaging_steps
    while sim.step < end:
        sim.run(min(schedule.average_every, end - sim.step), sample=True)
    sum_u, sum_uu, n2 = sim.pop_sums()
    f = units.velocity_factor
    u2 = sum_u / n2 * f
    uu2 = sum_uu / n2 * f * f
    n1 = avg.samples
    u1 = a.fields[:3].astype(np.float64)
    uu1 = 2.0 * a.fields[3] + (u1 * u1).sum(axis=0)
    ub = (n1 * u1 + n2 * u2) / (n1 + n2)
    uub = (n1 * uu1 + n2 * uu2) / (n1 + n2)
    b = np.concatenate([ub, 0.5 * np.maximum(uub - (ub * ub).sum(axis=0), 0.0)[None]])
    fluid = ~scene.occupancy
    diff = {c: float(np.linalg.norm((a.fields[i] - b[i])[fluid]) / np.linalg.norm(b[i][fluid]))
            for i, c in enumerate(FIELD_CHANNELS)}
    return {"scene": name, "scale": scale, "wall_s": round(time.perf_counter() - t0, 1),
            "startup_ft": round(avg.startup_flow_throughs, 2), "averaging_ft": round(avg.averaging_flow_throughs, 2),
            "converged": avg.converged, "recorded_error": {c: round(v, 4) for c, v in avg.relative_error.items()},
            "a_vs_twice": {c: round(v, 4) for c, v in diff.items()}}


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    common = ArgumentParser(add_help=False)
    common.add_argument("--json", type=Path, default=None, help="also write the result here")
    ds = sub.add_parser("dataset", help="distribution of the recorded sampling errors", parents=[common])
    ds.add_argument("directory", type=Path)
    tw = sub.add_parser("twice", help="converged runs against runs twice as long", parents=[common])
    tw.add_argument("--scales", nargs="+", choices=tuple(SCALES), default=list(SCALES))
    tw.add_argument("--scenes", nargs="+", default=None, help="geometry ids (default: 5 per scale)")
    tw.add_argument("--cap", type=argument(minimum=0, strict=True), default=60.0)
    tw.add_argument("--target-u", type=argument(minimum=0, strict=True), default=0.01)
    tw.add_argument("--target-k", type=argument(minimum=0, strict=True), default=0.1)
    tw.add_argument("--seed", type=argument(minimum=0, integer=True), default=1)
    args = parser.parse_args(argv)
    if args.mode == "dataset":
        if not args.directory.is_dir():
            sys.exit(f"error: {args.directory} is not a directory")
        result = dataset_report(args.directory)
    else:
        names = args.scenes or [s for scale in args.scales for s in {"tunnel": TUNNEL_SCENES, "city": CITY_SCENES}[scale]]
        result = []
        for name in names:
            row = twice(name, args.cap, args.target_u, args.target_k, args.seed)
            result.append(row)
            if "error" in row:
                print(f"{name}: unstable ({row['error']})", flush=True)
                continue
            rec, d = row["recorded_error"], row["a_vs_twice"]
            print(f"{name} ({row['wall_s']} s): start-up {row['startup_ft']} FT, averages {row['averaging_ft']} FT, "
                  f"converged {row['converged']}; A vs twice as long: "
                  + "  ".join(f"{c} {d[c]:.2%} (recorded {rec[c]:.2%})" for c in FIELD_CHANNELS), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1, default=str))


if __name__ == "__main__":
    main()
