"""The turbulent atmospheric inlet in an empty domain: intensity and mean profile against their targets.

    python bench/inflow.py                          # both scales (~10 min on one core)
    python bench/inflow.py --scale city --cap 80
    python bench/inflow.py --json out.json

For each scale, the dataset's grid with no building (tunnel 40 x 24 x 24 at 0.125 m with the
``tunnel`` preset over z0 = 0.002 m; city 64 x 64 x 32 at 4 m with ``en1991`` over z0 = 0.5 m),
the scenario engine (lbmpy, log-law floor, 1 thread) and a converge schedule (targets
``--target-u`` / ``--target-k``, cap ``--cap`` flow-throughs). At 1/4, 1/2 and 3/4 of the domain
length it prints, per height, the spanwise mean of u over the log law and the turbulence
intensity over its target, ``sqrt(k / k_target)`` (the isotropic intensity ``sqrt(2k/3) / U``
against the target's), with the maximum deviation over all heights and over the heights above
the first two cells. The goals: intensity within +-20 % of the target, mean profile within 5 %
of the log law.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from windplan.cfd import Inflow, Schedule, flow_through_steps, make_solver
from windplan.checks import ArgumentParser, argument
from windplan.conventions import cell_centres
from windplan.geometry import Scene

SCALES = {
    "tunnel": {"shape": (40, 24, 24), "dx": 0.125, "z0": 0.002, "z_ref": 1.0, "turbulence": "tunnel"},
    "city": {"shape": (64, 64, 32), "dx": 4.0, "z0": 0.5, "z_ref": 10.0, "turbulence": "en1991"},
}
FRACTIONS = (0.25, 0.5, 0.75)


def measure(scale: str, speed: float, cap: float, target_u: float, target_k: float, seed: int) -> dict:
    spec = SCALES[scale]
    scene = Scene(np.zeros(spec["shape"], dtype=bool), dx=spec["dx"], name=f"empty-{scale}")
    inflow = Inflow(speed, z0=spec["z0"], z_ref=spec["z_ref"], turbulence=spec["turbulence"])
    units = inflow.lattice_units(scene.dx, scene.extent[2])
    per = flow_through_steps(scene.extent[0], speed, units)
    schedule = Schedule.from_flow_throughs(cap, 1.0, 0.02, per,
                                           converge={"targets": {"u": target_u, "k": target_k}})
    solver = make_solver("lbmpy", threads=1, floor="log_law")
    t0 = time.perf_counter()
    result = solver.solve(scene, inflow, schedule, seed=seed)
    wall = time.perf_counter() - t0
    if not result.stable:
        raise SystemExit(f"error: the {scale} run went unstable: {result.diagnostics.reason}")
    nx, _, nz = scene.shape
    z = cell_centres(nz, scene.dx)
    law = inflow.velocity(z)
    k_target = inflow.target_tke(z)
    out = {"scale": scale, "grid": list(scene.shape), "wall_s": round(wall, 1), "averaging": result.averaging.as_dict(),
           "heights_m": z.round(3).tolist(), "planes": {}}
    for frac in FRACTIONS:
        i = int(frac * nx)
        u = result.u[i].mean(axis=0) / law
        intensity = np.sqrt(result.k[i].mean(axis=0) / k_target)
        out["planes"][str(frac)] = {
            "u_over_log_law": u.round(4).tolist(), "intensity_over_target": intensity.round(4).tolist(),
            "max_u_dev": float(np.abs(u - 1).max()), "max_u_dev_above_2_cells": float(np.abs(u[2:] - 1).max()),
            "max_intensity_dev": float(np.abs(intensity - 1).max()),
            "max_intensity_dev_above_2_cells": float(np.abs(intensity[2:] - 1).max())}
    return out


def report(res: dict) -> None:
    a = res["averaging"]
    print(f"{res['scale']}: {'x'.join(map(str, res['grid']))} cells, {res['wall_s']} s; start-up "
          f"{a['startup_flow_throughs']:.1f} and averages over {a['averaging_flow_throughs']:.1f} flow-throughs, "
          f"sampling errors u {a['relative_error']['u']:.2%} k {a['relative_error']['k']:.1%} ({a['reason']})")
    z = res["heights_m"]
    for frac, p in res["planes"].items():
        print(f"  x = {frac} L: max |u / log law - 1| {p['max_u_dev']:.1%} (above 2 cells {p['max_u_dev_above_2_cells']:.1%}); "
              f"max |I / I_target - 1| {p['max_intensity_dev']:.1%} (above 2 cells {p['max_intensity_dev_above_2_cells']:.1%})")
        picks = sorted({0, 1, 2, len(z) // 4, len(z) // 2, 3 * len(z) // 4, len(z) - 1})
        print("    z [m]     " + " ".join(f"{z[k]:7.3g}" for k in picks))
        print("    u / law   " + " ".join(f"{p['u_over_log_law'][k]:7.3f}" for k in picks))
        print("    I / I_t   " + " ".join(f"{p['intensity_over_target'][k]:7.3f}" for k in picks))


def main(argv: list[str] | None = None) -> None:
    parser = ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scale", choices=(*SCALES, "both"), default="both")
    parser.add_argument("--speed", type=argument(minimum=0, strict=True), default=4.0, help="reference speed [m/s]")
    parser.add_argument("--cap", type=argument(minimum=0, strict=True), default=60.0, help="flow-throughs at most")
    parser.add_argument("--target-u", type=argument(minimum=0, strict=True), default=0.01)
    parser.add_argument("--target-k", type=argument(minimum=0, strict=True), default=0.05)
    parser.add_argument("--seed", type=argument(minimum=0, integer=True), default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    results = [measure(s, args.speed, args.cap, args.target_u, args.target_k, args.seed)
               for s in (SCALES if args.scale == "both" else [args.scale])]
    for res in results:
        report(res)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
