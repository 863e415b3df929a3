"""Throughput of the Lattice-Boltzmann engines, averaging overhead, and outlet density drift.

    python bench/lbm.py                      # MLUPS at 64x32x32 and 128x64x48, averaging overhead
    python bench/lbm.py --drift              # also: mean-density drift of the outlet treatments
    python bench/lbm.py --threads 1 --repeats 9
    python bench/lbm.py --xlb-steps 20       # XLB (if installed) in the same run, and the lbmpy/XLB ratio
    python bench/lbm.py --threads 1 --only-campaign   # just the campaign samples, dataset-v2 vs v3 engine path

Campaign samples: whole ``solve`` calls at the dataset's grids (40 x 24 x 24 tunnel at 0.125 m,
64 x 64 x 32 city at 4 m; 4 flow-throughs, averages over the last 2 every 0.02), with the engine
path that made dataset-v2 (AVX-512 kernels where 16 lanes divide nx, bounce-back floor, laminar
inlet) and dataset-v3's (AVX2 kernels, log-law floor, turbulent inlet) alternating
in the same process; set-up (index lists, arrays) is inside each sample, kernel loading is not
(a campaign process loads them once).

The CPU may be shared: every figure is the best and the median of ``--repeats`` timed blocks,
and the averaging overhead is measured in alternating pairs (plain block, block sampled every
``--every`` steps the way ``run_schedule`` samples: ``run(every, sample=True)``) so that load
changes hit both sides alike. /proc/loadavg is printed with the results. A time step includes
the boundary kernels and the periodic copy.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time

import numpy as np

from windplan.cfd import Inflow, Schedule
from windplan.cfd.schedule import flow_through_steps
from windplan.checks import ArgumentParser, argument, check_number
from windplan.geometry import Scene


def city_scene(shape: tuple[int, int, int], dx: float = 4.0) -> Scene:
    """Two box buildings (7 and 11 cells tall) on an otherwise empty floor, clear of inlet and sponge."""
    nx, ny, nz = shape
    occ = np.zeros(shape, dtype=bool)
    occ[nx // 4:nx // 4 + nx // 16, ny // 4:ny // 4 + ny // 8, :min(7, nz - 2)] = True
    occ[nx // 2:nx // 2 + nx // 12, ny // 2:ny // 2 + ny // 6, :min(11, nz - 2)] = True
    return Scene(occ, dx=dx, name=f"bench{nx}x{ny}x{nz}")


def tunnel_scene(shape: tuple[int, int, int] = (40, 24, 24), dx: float = 0.125) -> Scene:
    """Two blocks on the tunnel floor (8 and 12 cells tall), clear of inlet and sponge."""
    occ = np.zeros(shape, dtype=bool)
    occ[12:16, 9:14, :8] = True
    occ[20:23, 4:8, :12] = True
    return Scene(occ, dx=dx, name="bench-tunnel")


def _loadavg() -> str:
    with open("/proc/loadavg", encoding="ascii") as fh:
        return " ".join(fh.read().split()[:3])


def campaign_samples(threads: int, repeats: int) -> None:
    """Wall time per campaign sample: dataset-v2's engine path against dataset-v3's, alternating in one process.

    v2: AVX-512 kernels where 16 lanes divide nx (how ``auto`` chose then), bounce-back floor,
    laminar inlet (what made dataset-v2). v3: ``auto`` (AVX2), the log-law floor and the
    synthetic turbulent inlet (what makes dataset-v3). The same 4 flow-through schedule, so
    the ratio is per cell update.
    """
    from windplan.cfd.lbmpy_engine import LbmpySolver
    from windplan.cfd.lbmpy_kernels import _cpu_flags

    def v2_vectorize(nx: int) -> str:  # how `auto` chose for dataset-v2: AVX-512 where 16 lanes divide nx
        return "avx512" if "avx512f" in _cpu_flags() and nx % 16 == 0 else "avx"
    cases = [("tunnel", tunnel_scene(), {"z0": 0.002, "z_ref": 1.0}, 3.0, 270.0, "tunnel"),
             ("city", city_scene((64, 64, 32)), {"z0": 0.5, "z_ref": 10.0}, 4.0, 250.0, "en1991")]
    print(f"\nCampaign samples ({threads} thread(s), 4 flow-throughs, averages over the last 2 every 0.02; "
          f"best and median of {repeats}, the two paths alternating):")
    for name, scene, log_law, speed, direction, turbulence in cases:
        inflows = {"v2": Inflow(speed, wind_from_deg=direction, **log_law),
                   "v3": Inflow(speed, wind_from_deg=direction, turbulence=turbulence, **log_law)}
        paths = {"v2": LbmpySolver(threads=threads, vectorize=v2_vectorize(scene.shape[0])),
                 "v3": LbmpySolver(threads=threads, floor="log_law")}
        units = inflows["v2"].lattice_units(scene.dx, scene.extent[2])
        schedule = Schedule.from_flow_throughs(4, 2, 0.02, flow_through_steps(scene.extent[0], speed, units))
        for solver in paths.values():
            solver.kernels(scene.shape[0])  # loaded once per campaign process, as there
        walls: dict[str, list[float]] = {k: [] for k in paths}
        setups: dict[str, list[float]] = {k: [] for k in paths}
        mlups: dict[str, list[float]] = {k: [] for k in paths}
        loads = [_loadavg()]
        for _ in range(repeats):
            for key, solver in paths.items():
                t0 = time.perf_counter()
                res = solver.solve(scene, inflows[key], schedule)
                walls[key].append(time.perf_counter() - t0)
                setups[key].append(res.diagnostics.setup_time_s)
                mlups[key].append(res.diagnostics.mlups)
                assert res.stable, res.diagnostics.reason
            loads.append(_loadavg())
        nx, ny, nz = scene.shape
        for key, solver in paths.items():
            vec = solver.kernels(nx).vectorize
            print(f"  {name} {nx}x{ny}x{nz}, {schedule.total_steps} steps, {key} [{vec}]: "
                  f"{min(walls[key]):.2f} s best, {statistics.median(walls[key]):.2f} s median per sample "
                  f"(set-up {statistics.median(setups[key]) * 1e3:.0f} ms); stepping {statistics.median(mlups[key]):.1f} "
                  f"MLUPS median")
        print(f"  {name}: v2 / v3 wall per sample {min(walls['v2']) / min(walls['v3']):.2f}x (best vs best), "
              f"{statistics.median(walls['v2']) / statistics.median(walls['v3']):.2f}x (median vs median); "
              f"/proc/loadavg {' -> '.join(loads)}")


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def _overhead(run_plain, run_sampled, steps: int, repeats: int) -> dict[str, float]:
    """Averaging overhead from alternating pairs (plain block, block sampling at the engine's sampled steps)."""
    plain, averaged = [], []
    for _ in range(repeats):
        plain.append(_timed(run_plain, steps))
        averaged.append(_timed(run_sampled, steps))
    ratios = [a / p for a, p in zip(averaged, plain)]
    return {"plain": plain, "median": statistics.median(ratios) - 1.0, "best": min(averaged) / min(plain) - 1.0}


def _stepping_and_sampling(sim, shape: tuple[int, int, int], steps: int, repeats: int,
                           everies: list[int]) -> tuple[list[float], dict[int, dict[str, float]]]:
    """MLUPS of the plain timed blocks, and the overhead of sampling every ``every`` steps for each of ``everies``."""
    overheads: dict[int, dict[str, float]] = {}
    plain: list[float] = []
    for every in everies:
        # What run_schedule does at sampled steps: the engine samples the last step of the block.
        def sampled(n: int, every: int = every) -> None:
            for _ in range(n // every):
                sim.run(every, sample=True)

        o = _overhead(sim.run, sampled, steps - steps % every, repeats)
        plain += o.pop("plain")
        overheads[every] = o
    return [float(np.prod(shape)) * steps / t / 1e6 for t in plain], overheads


def bench_lbmpy(shape: tuple[int, int, int], steps: int, repeats: int, threads: int,
                everies: list[int]) -> dict[str, object]:
    from windplan.cfd.lbmpy_engine import LbmpySolver

    solver = LbmpySolver(threads=threads)
    t0 = time.perf_counter()
    sim = solver.prepare(city_scene(shape), Inflow(5.0))
    setup = time.perf_counter() - t0
    sim.run(50)  # warm-up: page faults, OpenMP pool, caches
    sim.run(1, sample=True)
    mlups, overheads = _stepping_and_sampling(sim, shape, steps, repeats, everies)
    return {"setup_s": setup, "kernel_load_s": sim.kernels.compile_time_s, "best": max(mlups),
            "median": statistics.median(mlups), "overheads": overheads, "vectorize": sim.kernels.vectorize}


def bench_xlb(shape: tuple[int, int, int], steps: int, repeats: int, everies: list[int]) -> dict[str, object]:
    """XLB (JAX backend) on the same city scene: MLUPS of plain stepping and the averaging overhead.

    The first calls (tracing and XLA compilation of the jitted loop and of the moments) are
    made before any timing; every timed call ends with ``block_until_ready`` inside ``run``.
    """
    from windplan.cfd.xlb_engine import XlbSolver

    solver = XlbSolver()
    t0 = time.perf_counter()
    sim = solver.prepare(city_scene(shape), Inflow(5.0))
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim.run(5)  # the first call traces and compiles the jitted loop
    compile_s = time.perf_counter() - t0
    sim.run(1, sample=True)  # ... and this one the moments
    sim.run(steps)  # one untimed block at the timed length
    mlups, overheads = _stepping_and_sampling(sim, shape, steps, repeats, everies)
    return {"setup_s": setup, "compile_s": compile_s, "best": max(mlups), "median": statistics.median(mlups),
            "devices": sim.runner.devices, "overheads": overheads}


def _overhead_text(overheads: dict[int, dict[str, float]]) -> str:
    return "; ".join(f"averaging every {e} step{'s' if e > 1 else ''} costs {100 * o['median']:+.1f} % "
                     f"(median of pairs), {100 * o['best']:+.1f} % (best vs best)" for e, o in overheads.items())


def drift(shape: tuple[int, int, int], steps: int, threads: int) -> None:
    """Mean fluid density over ``steps`` steps for the outlet treatments, at city scale (dx = 4 m, U = 5 m/s)."""
    from windplan.cfd.lbmpy_engine import LbmpySolver

    scene = city_scene(shape)
    cases = [("fixed_density", None), ("fixed_density", 0), ("extrapolation", None), ("extrapolation", 0)]
    schedule = Schedule(steps, steps, 1, check_every=max(1, steps // 10))
    print(f"\nDensity drift, {shape[0]}x{shape[1]}x{shape[2]}, {steps} steps, two buildings, Smagorinsky C = 0.2")
    print(f"  {'outlet':<14} {'sponge':>6} {'verdict':<9} {'rho_mean first -> last':>24} {'drift':>8} "
          f"{'rho min..max':>16} {'peak u_lat':>10}")
    for outlet, buffer in cases:
        solver = LbmpySolver(threads=threads, outlet=outlet, buffer_cells=buffer)
        res = solver.solve(scene, Inflow(5.0), schedule)
        d = res.diagnostics
        hist = d.density_history
        sponge = solver.buffer_cells_for(shape[0])
        print(f"  {outlet:<14} {sponge:>6} {'stable' if d.stable else 'UNSTABLE':<9} "
              f"{hist[0][1]:>11.4f} -> {hist[-1][1]:<10.4f} {d.density_drift:>+8.4f} "
              f"{d.density_min:>7.4f}..{d.density_max:<7.4f} {d.peak_lattice_velocity:>10.3f}")
        if not d.stable:
            print(f"    reason: {d.reason}")


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=2)
    parser.add_argument("--steps", type=argument(minimum=1, integer=True), default=100, help="time steps per timed block")
    parser.add_argument("--repeats", type=argument(minimum=1, integer=True), default=5)
    parser.add_argument("--every", default="1,10",
                        help="steps between samples in the overhead test, comma-separated (1 is the worst case)")
    parser.add_argument("--drift", action="store_true", help="also measure the outlet density drift")
    parser.add_argument("--drift-steps", type=argument(minimum=1, integer=True), default=5000)
    parser.add_argument("--xlb-steps", type=argument(minimum=1, integer=True), default=20, help="time steps per timed XLB block (it is slower)")
    parser.add_argument("--xlb-repeats", type=argument(minimum=1, integer=True), default=3)
    parser.add_argument("--no-xlb", action="store_true", help="skip XLB even when it is installed")
    parser.add_argument("--campaign-repeats", type=argument(minimum=0, integer=True), default=3, help="samples per path and grid (0 skips them)")
    parser.add_argument("--only-campaign", action="store_true", help="only the campaign samples")
    args = parser.parse_args()
    try:
        everies = [check_number(e, "each", minimum=1, integer=True, shown=e) for e in args.every.split(",")]
    except ValueError as exc:
        parser.error(f"argument --every: {exc}")
    if args.only_campaign:
        campaign_samples(args.threads, max(1, args.campaign_repeats))
        return
    loadavg = _loadavg

    print(f"lbmpy engine, {args.threads} OpenMP thread(s), fp32 D3Q19 SRT + Smagorinsky; "
          f"/proc/loadavg before: {loadavg()}")
    for shape in [(64, 32, 32), (128, 64, 48)]:
        r = bench_lbmpy(shape, args.steps, args.repeats, args.threads, everies)
        print(f"  lbmpy {shape[0]}x{shape[1]}x{shape[2]} [{r['vectorize']}]: best {r['best']:.1f} MLUPS, "
              f"median {r['median']:.1f} MLUPS; {_overhead_text(r['overheads'])}; "
              f"set-up {r['setup_s']:.2f} s (kernel load {r['kernel_load_s']:.2f} s)")
        if args.no_xlb or importlib.util.find_spec("xlb") is None:
            print(f"  XLB {shape[0]}x{shape[1]}x{shape[2]}: not measured "
                  f"({'--no-xlb' if args.no_xlb else 'xlb not installed'})")
            continue
        x = bench_xlb(shape, args.xlb_steps, args.xlb_repeats, everies)
        print(f"  XLB   {shape[0]}x{shape[1]}x{shape[2]} [JAX, {x['devices']} device(s), fp32 D3Q19 Smagorinsky-BGK]: "
              f"best {x['best']:.2f} MLUPS, median {x['median']:.2f} MLUPS; {_overhead_text(x['overheads'])}; "
              f"set-up {x['setup_s']:.1f} s, first call (jit) {x['compile_s']:.1f} s")
        print(f"  lbmpy / XLB: {r['best'] / x['best']:.1f}x (best vs best), {r['median'] / x['median']:.1f}x "
              f"(median vs median); goal >= 20x")
    print(f"/proc/loadavg after: {loadavg()}")
    if args.campaign_repeats > 0:
        campaign_samples(args.threads, args.campaign_repeats)
    if args.drift:
        drift((64, 32, 32), args.drift_steps, args.threads)


if __name__ == "__main__":
    main()
