"""Surface-mounted cube: mean reattachment length behind it, against Martinuzzi & Tropea (1993).

    python bench/cube.py                     # H = 8 cells, 20,000 steps (about a minute on 2 cores)
    python bench/cube.py --cells 10 --steps 30000
    python bench/cube.py --engine xlb --cells 6 --steps 12000   # the XLB engine (about 20x slower)

Martinuzzi & Tropea measured a cube of height H in a channel of height 2H at Re_H = 4e4 and
found the mean recirculation behind it to reattach on the floor at x_r / H = 1.612 from the
cube's rear face. Here: the lbmpy engine (or ``--engine xlb``), a cube of ``--cells`` cells, 2H of height under a
free-slip top (their channel had a wall), periodic sides 6H apart, a log-law inflow, and
Re_H = 4e4 in air. x_r is where the time-averaged streamwise velocity in the first cell above
the floor, on the centre line, turns from negative to positive behind the cube (linear
interpolation between cell centres).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from windplan.cfd import Inflow, Schedule
from windplan.geometry import Scene

PUBLISHED_XR_OVER_H = 1.612  # Martinuzzi & Tropea (1993), J. Fluids Eng. 115:85-92


def reattachment_length(u_floor: np.ndarray, rear_face_index: int) -> float | None:
    """Distance [cells] from the rear face (at ``rear_face_index``) to the first - to + change of ``u_floor``.

    ``u_floor[i]`` is the mean u at cell centre ``i + 0.5``; None when the flow never reverses or never reattaches.
    """
    behind = u_floor[rear_face_index:]
    negative = np.nonzero(behind < 0.0)[0]
    if negative.size == 0:
        return None
    for i in range(int(negative[0]), behind.size - 1):
        if behind[i] < 0.0 <= behind[i + 1]:
            x0 = rear_face_index + i + 0.5
            return x0 + behind[i] / (behind[i] - behind[i + 1]) - rear_face_index
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cells", type=int, default=8, help="cube height H in cells")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--smagorinsky", type=float, default=0.2)
    parser.add_argument("--engine", choices=("lbmpy", "xlb"), default="lbmpy",
                        help="CFD engine (xlb: JAX backend, D3Q19 Smagorinsky-BGK; --threads is ignored)")
    args = parser.parse_args()

    from windplan.cfd import make_solver

    h = args.cells
    upstream, downstream = 3 * h, 8 * h
    options = {"smagorinsky": args.smagorinsky}
    if args.engine == "lbmpy":
        options["threads"] = args.threads
    solver = make_solver(args.engine, **options)
    nx = upstream + h + downstream
    nx += solver.buffer_cells_for(nx)
    ny, nz = 6 * h, 2 * h
    occ = np.zeros((nx, ny, nz), dtype=bool)
    y0 = (ny - h) // 2
    occ[upstream:upstream + h, y0:y0 + h, :h] = True
    height_m = 0.05  # Re_H = U H / nu = 12 m/s * 0.05 m / 1.5e-5 m^2/s = 4e4
    dx = height_m / h
    scene = Scene(occ, dx=dx, name=f"cube{h}")
    inflow = Inflow(12.0, z0=1e-4, z_ref=height_m)
    schedule = Schedule(args.steps, args.steps // 2, 20, check_every=1000)

    t0 = time.perf_counter()
    res = solver.solve(scene, inflow, schedule)
    d = res.diagnostics
    print(f"{args.engine}: cube H = {h} cells, grid {nx}x{ny}x{nz}, {d.steps} steps, {d.samples} samples, "
          f"{d.mlups:.1f} MLUPS, {time.perf_counter() - t0:.1f} s; {d.verdict}; "
          f"density {d.density_min:.4f}..{d.density_max:.4f}, peak u_lat {d.peak_lattice_velocity:.3f}, "
          f"tau - 0.5 = {d.units['tau'] - 0.5:.2e}")
    if not d.stable:
        return
    centre = y0 + h // 2
    u_floor = 0.5 * (res.u[:, centre - 1, 0] + res.u[:, centre, 0])
    xr = reattachment_length(u_floor, upstream + h)
    ours = "no reattachment found" if xr is None else f"{xr / h:.2f}"
    print(f"x_r / H: ours {ours}   Martinuzzi & Tropea (1993) {PUBLISHED_XR_OVER_H}")
    print("near-floor centre-line mean u / U behind the cube, per H/2:",
          np.round(u_floor[upstream + h::max(1, h // 2)][:12] / inflow.speed, 2))


if __name__ == "__main__":
    main()
