"""Surface-mounted cube: mean reattachment length behind it, against Martinuzzi & Tropea (1993).

    python bench/cube.py                                # H = 8 cells, 3,000 H steps, C = 0.1 (~35 s, 1 thread)
    python bench/cube.py --cells 16 --steps 44000 --intensity 0.05   # a turbulent inflow (the default) at H = 16
    python bench/cube.py --intensity 0 --floor no_slip  # the steady log-law inflow over bounce-back of before
    python bench/cube.py --cells 12                     # ~3 min
    python bench/cube.py --cells 16 --steps 44000       # ~10 min
    python bench/cube.py --engine xlb --cells 6 --steps 12000   # the XLB engine (about 20x slower)

Martinuzzi & Tropea measured a cube of height H in a channel of height 2H at Re_H = 4e4 (fully
developed turbulent channel inflow) and found the mean recirculation behind it to reattach on
the floor at x_r / H = 1.612 from the cube's rear face. Here: the lbmpy engine (or
``--engine xlb``), a cube of ``--cells`` cells, 2H of height under a free-slip top (their channel
had a wall), periodic sides ``--width`` H apart, a log-law inflow with synthetic turbulence of
intensity ``--intensity`` (5 % by default, the centre of a turbulent channel; 0 for the steady inflow)
and length ``--length`` H (the channel's half height), over the ``--floor`` wall model (log law by
default), Re_H = 4e4 in air (tau - 0.5 ~ 1e-5: the Smagorinsky model carries all the dissipation).

Measuring x_r
    The mean streamwise velocity u on the centre line in the first cell above the floor
    (z = H / (2 cells)), averaged over the two centre cells of the even-width cube. Behind the
    rear face it is first positive (the corner vortex), then negative (the main recirculation),
    then positive again. At these resolutions it carries cell-scale wiggles of a few % of U, so
    the first - to + change is not robust (it can sit inside the recirculation): x_r is the *last*
    - to + change within ``--search`` H of the rear face (linear interpolation between cell
    centres), and the first one is printed beside it; their gap is the measuring ambiguity.
    The averaging window (second half of the run by default) is split into ``--blocks`` blocks:
    the spread of x_r over the blocks shows whether the mean is converged in time.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from windplan.cfd import Inflow
from windplan.checks import ArgumentParser, argument
from windplan.geometry import Scene

PUBLISHED_XR_OVER_H = 1.612  # Martinuzzi & Tropea (1993), J. Fluids Eng. 115:85-92


def crossings(u_floor: np.ndarray, rear_face_index: int, search_cells: int | None = None) -> list[float]:
    """Distances [cells] from the rear face to every - to + change of ``u_floor`` behind it.

    ``u_floor[i]`` is the mean u at cell centre ``i + 0.5``; the rear face lies at ``rear_face_index``.
    Only changes after the first negative value count (the corner vortex right behind the face
    is positive), and only within ``search_cells`` of the face when given.
    """
    behind = u_floor[rear_face_index:]
    if search_cells is not None:
        behind = behind[:search_cells]
    negative = np.nonzero(behind < 0.0)[0]
    if negative.size == 0:
        return []
    out = []
    for i in range(int(negative[0]), behind.size - 1):
        if behind[i] < 0.0 <= behind[i + 1]:
            out.append(i + 0.5 + behind[i] / (behind[i] - behind[i + 1]))
    return out


def reattachment_length(u_floor: np.ndarray, rear_face_index: int, search_cells: int | None = None) -> float | None:
    """x_r [cells]: the last - to + change of ``u_floor`` behind the rear face (see :func:`crossings`); None if none."""
    found = crossings(u_floor, rear_face_index, search_cells)
    return found[-1] if found else None


def cube_scene(h: int, width: float, upstream: float, downstream: float, buffer_cells) -> tuple[Scene, dict[str, int]]:
    """The cube of ``h`` cells in its channel (lengths in H); ``buffer_cells(nx)`` is the engine's sponge length."""
    up, down = round(upstream * h), round(downstream * h)
    nx = up + h + down
    nx += buffer_cells(nx)
    ny, nz = round(width * h), 2 * h
    occ = np.zeros((nx, ny, nz), dtype=bool)
    y0 = (ny - h) // 2
    occ[up:up + h, y0:y0 + h, :h] = True
    height_m = 0.05  # Re_H = U H / nu = 12 m/s * 0.05 m / 1.5e-5 m^2/s = 4e4
    return Scene(occ, dx=height_m / h, name=f"cube{h}"), {"rear": up + h, "y0": y0, "nx": nx, "ny": ny, "nz": nz}


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cells", type=argument(minimum=2, integer=True), default=8, help="cube height H in cells")
    parser.add_argument("--steps", type=argument(minimum=1, integer=True), default=None, help="time steps (default 3,000 H: the same time in H/U)")
    parser.add_argument("--average-from", type=argument(minimum=0, maximum=1, strict_maximum=True), default=0.5, help="fraction of the run before averaging")
    parser.add_argument("--every", type=argument(minimum=1, integer=True), default=20, help="steps between samples")
    parser.add_argument("--blocks", type=argument(minimum=1, integer=True), default=4, help="blocks of the averaging window for the spread")
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=1)
    parser.add_argument("--smagorinsky", type=argument(minimum=0), default=0.1)
    parser.add_argument("--width", type=argument(minimum=0, strict=True), default=6.0, help="periodic spacing of the cubes [H]")
    parser.add_argument("--upstream", type=argument(minimum=0, strict=True), default=3.0, help="inlet to front face [H]")
    parser.add_argument("--downstream", type=argument(minimum=0, strict=True), default=8.0, help="rear face to sponge [H]")
    parser.add_argument("--search", type=argument(minimum=0, strict=True), default=4.0, help="x_r is searched within this distance [H]")
    parser.add_argument("--intensity", type=argument(minimum=0, maximum=1), default=0.05,
                        help="inflow turbulence intensity (0: steady)")
    parser.add_argument("--length", type=argument(minimum=0, strict=True), default=1.0, help="inflow integral length [H]")
    parser.add_argument("--floor", choices=("log_law", "no_slip"), default="log_law", help="floor treatment (lbmpy)")
    parser.add_argument("--engine", choices=("lbmpy", "xlb"), default="lbmpy",
                        help="CFD engine (xlb: JAX backend, D3Q19 Smagorinsky-BGK; --threads is ignored)")
    args = parser.parse_args()

    from windplan.cfd import make_solver

    h = args.cells
    steps = args.steps or 3000 * h
    options: dict[str, object] = {"smagorinsky": args.smagorinsky}
    if args.engine == "lbmpy":
        options["threads"] = args.threads
        options["floor"] = args.floor
    solver = make_solver(args.engine, **options)
    scene, g = cube_scene(h, args.width, args.upstream, args.downstream, solver.buffer_cells_for)
    turbulence = None
    if args.intensity > 0:
        turbulence = {"profile": "uniform", "intensity": args.intensity, "length_scale": args.length * scene.dx * h,
                      "sigma_ratios": [0.75, 0.5], "plane_ratios": [0.5, 0.5], "shear_stress": False}
    inflow = Inflow(12.0, z0=1e-4, z_ref=0.05, turbulence=turbulence)

    t0 = time.perf_counter()
    sim = solver.prepare(scene, inflow)
    u_h = float(sim.units.velocity_to_lattice(inflow.speed))  # lattice speed at the cube height
    start = max(1, int(args.average_from * steps))
    edges = np.linspace(start, steps, args.blocks + 1).round().astype(int)[1:]
    print(f"{args.engine}: cube H = {h} cells, grid {g['nx']}x{g['ny']}x{g['nz']}, C = {args.smagorinsky}, "
          f"inflow intensity {args.intensity:g} (L = {args.length:g} H), floor {args.floor}, "
          f"tau - 0.5 = {sim.units.tau - 0.5:.2e}, U_H = {u_h:.4f} cells/step; {steps} steps = {steps * u_h / h:.0f} H/U, "
          f"averaging every {args.every} from step {start} ({(steps - start) * u_h / h:.0f} H/U)", flush=True)
    snapshots: list[tuple[int, np.ndarray]] = []
    check_every = 1000
    samples = set(range(start, steps + 1, args.every)) | {int(e) for e in edges}
    events = sorted(samples | set(range(check_every, steps + 1, check_every)) | {steps})
    for event in events:
        sim.run(event - sim.step, sample=event in samples)
        if event % check_every == 0 or event == steps:
            res = sim.check()
            if not res.stable:
                print(f"unstable: {res.reason}")
                return
        if event in edges:
            snapshots.append((sim.samples, sim.averages()[0].copy()))
    wall = time.perf_counter() - t0
    mean, tke = sim.averages()
    print(f"  {wall:.0f} s ({np.prod(scene.shape) * steps / wall / 1e6:.1f} MLUPS incl. set-up), {sim.samples} samples; "
          f"density {res.density_min:.4f}..{res.density_max:.4f}, peak u_lat {res.peak_velocity:.3f}")

    centre = g["y0"] + h // 2
    search = round(args.search * h)

    def floor_u(m: np.ndarray, k: int = 0) -> np.ndarray:
        return 0.5 * (m[0, :, centre - 1, k] + m[0, :, centre, k])

    blocks, prev_n, prev_m = [], 0, 0.0
    for n, m in snapshots:
        block = (n * m - prev_n * prev_m) / (n - prev_n)
        prev_n, prev_m = n, m
        xr = reattachment_length(floor_u(block), g["rear"], search)
        blocks.append(np.nan if xr is None else xr / h)
    found = crossings(floor_u(mean), g["rear"], search)
    wake = tke[g["rear"]:g["rear"] + 2 * h, centre - h:centre + h, :h].mean() / u_h**2
    if not found:
        print(f"x_r / H: no reattachment found within {args.search} H   Martinuzzi & Tropea (1993) {PUBLISHED_XR_OVER_H}")
    else:
        spread = f"{statistics.pstdev(blocks):.2f}" if np.all(np.isfinite(blocks)) else "n/a"
        print(f"x_r / H: ours {found[-1] / h:.2f} (first - to + change {found[0] / h:.2f}, {len(found)} change(s)); "
              f"per block {np.round(blocks, 2).tolist()} (spread {spread})   "
              f"Martinuzzi & Tropea (1993) {PUBLISHED_XR_OVER_H}")
    for k in (1, 2):
        xr = reattachment_length(floor_u(mean, k), g["rear"], search)
        print(f"  same at z = {(k + 0.5) / h:.3f} H (cell {k}): {'none' if xr is None else f'{xr / h:.2f}'}")
    print(f"  wake k / U_H^2 (2H behind the rear face, below H): {wake:.2e}"
          f"{'  (steady wake: the LES damps the unsteadiness)' if wake < 1e-3 else ''}")
    print("  near-floor centre-line mean u / U_H behind the rear face, per cell:",
          np.round(floor_u(mean)[g["rear"]:g["rear"] + search] / u_h, 2).tolist())


if __name__ == "__main__":
    main()
