"""Speed and memory of the FiLM U-Net surrogate on this machine.

    python bench/model.py --quick          # skips the paper-size network at 256 x 256 x 80 (~100 s)
    python bench/model.py                  # everything
    python bench/model.py --threads 1 --repeats 5
    python bench/model.py --only-city      # the city model against the CFD it replaces (below)
    python bench/model.py --only-city --city-cfd flow.h5   # ... judged against a plan-size CFD run too

Cases (batch 1, fp32, CPU): a training step (forward, masked loss, backward, AdamW) at
64 x 64 x 24; inference through :meth:`Surrogate.predict_model_frame` (padding included) at
64 x 64 x 24 and 256 x 256 x 80; and for ``cpu_small`` the planner's full
:meth:`Surrogate.predict` at 256 x 256 x 80 with a wind from 225 deg (rotation, signed
distance, network, rotation back). Each case runs in its own process so that its peak
resident memory is its own. The CPU may be shared: every time is the median of
``--repeats`` runs after a warm-up, and every case is also given as a ratio to a baseline
measured in the same run (one 8 -> 8 channel 3x3x3 convolution over the same grid), which
cancels most of the machine's load.

**The city case** (``city``, one process): the densest Helsinki tile at the city plan size
(256 x 256 x 32 at 4 m, buildings clipped at the 500 m footprint, as ``plan.py scenario=helsinki``
builds it), a 5 m/s wind from 225 deg. It times the city surrogate's full
:meth:`Surrogate.predict` (``--city-checkpoint``, default ``data/models/surrogate_city.pt``;
without one, the ``cpu_small`` network with random weights at 4 m stands in and the table says
so: the time depends on the architecture, not on the weights) and then, in the same process on
the same scene and wind, the lbmpy CFD it replaces (``--cfd-threads``, 1 as the campaigns run):
the set-up (boundary lists, initial state), ``--cfd-steps`` plain time steps, and single sampled
steps. The CFD's wall time is **projected** to the dataset schedule (4 flow-throughs, averages
over the last 2 every 0.02: ``'schedule.flow_throughs=[4,2,0.02]'``) as set-up + total steps x
step time + samples x the extra cost of a sampled step; stability checks are left out (small).
Only the CFD is scaled; the surrogate's time is measured whole.

With ``--city-cfd`` (a plan-size CFD shard, schema v1 or v2, world frame, e.g. from ``python simulate.py
scenario=helsinki ...``) the city case takes that file's scene, speed and wind instead, projects the CFD to
the steps the file's schedule records (a converged run: the steps it took), and judges the surrogate's
prediction against the file's fields as ``bench/city_tile.py`` does (normalised L2 overall and per channel,
the file's noise floor, the open-upstream speed against the log law, the stride peak), in this process.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from windplan.checks import ArgumentParser, argument

GRIDS = {"small": (64, 64, 24), "paper": (256, 256, 80), "city": (256, 256, 32)}
CITY_CHECKPOINT = Path(__file__).resolve().parents[1] / "data" / "models" / "surrogate_city.pt"


def _stats(dx: float, nz: int) -> Any:
    from windplan.data.stats import NormStats

    return NormStats(mean=[3.0, 0.0, 0.0, 0.5], std=[1.5, 0.5, 0.3, 0.6], sdf_scale=20.0, height_scale=nz * dx,
                     speed_scale=6.5, speed_min=0.5, speed_max=6.5, n_samples=1)


def _scene(grid: tuple[int, int, int], dx: float = 4.0) -> Any:
    import numpy as np

    from windplan.geometry import Scene

    rng = np.random.default_rng(0)
    nx, ny, nz = grid
    occ = np.zeros(grid, dtype=bool)
    for _ in range(max(4, nx * ny // 400)):
        x, y = rng.integers(nx // 8, nx - nx // 8), rng.integers(4, ny - 4)
        occ[x:x + max(2, nx // 32), y:y + max(2, ny // 32), : rng.integers(2, max(3, nz // 2))] = True
    return Scene(occ, dx=dx, name="bench")


def _median_time(fn: Any, repeats: int) -> tuple[float, list[float]]:
    fn()  # warm-up: oneDNN picks its kernels for this shape on the first call
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def city_tile() -> Any:
    """The densest 500 m Helsinki tile, clipped, in 256 x 256 x 32 cells at 4 m (``plan.py scenario=helsinki``)."""
    from windplan.geometry.tiles import load_tile

    root = Path(__file__).resolve().parents[1]
    return load_tile(root / "data" / "osm" / "helsinki_centre.osm.pbf", footprint=500.0, dx=4.0,
                     shape=GRIDS["city"], clip=True)


def run_city(checkpoint: str, repeats: int, cfd_steps: int, cfd_threads: int, cfd_file: str | None = None) -> dict[str, Any]:
    """The city surrogate's predict and the lbmpy CFD on the same tile and wind, in this process (see the docstring)."""
    import json as json_

    import numpy as np
    import torch

    from windplan.cfd import Inflow
    from windplan.cfd.lbmpy_engine import LbmpySolver
    from windplan.cfd.schedule import Schedule, flow_through_steps
    from windplan.model import PRESETS, FilmUNet, Surrogate, count_parameters, load_surrogate

    scene = city_tile()
    speed, wind_from = 5.0, 225.0
    sample = None
    if cfd_file:
        from windplan.cfd.shards import iter_samples
        from windplan.geometry import Scene

        sample = next(iter_samples(cfd_file))
        a = sample.attrs
        scene = Scene(sample.occupancy, dx=float(a["dx"]), origin=tuple(a["origin"]), name=sample.sample_id)
        speed, wind_from = float(a["speed"]), float(a["wind_from_deg"])
    out: dict[str, Any] = {"preset": "city", "kind": "city", "grid": "x".join(map(str, scene.shape)),
                           "threads": torch.get_num_threads(), "cfd_threads": cfd_threads}
    if Path(checkpoint).is_file():
        surrogate = load_surrogate(checkpoint, dx=scene.dx)
        out["model"] = str(checkpoint)
    else:
        torch.manual_seed(0)
        surrogate = Surrogate(FilmUNet(**PRESETS["cpu_small"]), _stats(scene.dx, scene.shape[2]), dx=scene.dx)
        out["model"] = "cpu_small, untrained stand-in (no city checkpoint)"
    out["params"] = count_parameters(surrogate.net)
    out["window"] = list(surrogate.window) if surrogate.window else None
    out["seconds"], out["all"] = _median_time(lambda: surrogate.predict(scene, speed, wind_from), repeats)
    out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # before the CFD allocates
    if sample is not None:
        import city_tile as judge  # bench/city_tile.py, beside this file

        from windplan.geometry.rotation import to_model_frame

        pred = surrogate.predict(scene, speed, wind_from)
        out["cfd_file"] = str(cfd_file)
        out["errors"] = judge.errors(pred, sample.fields, sample.occupancy, surrogate.channels, wind_from)
        out["noise_floor"] = (judge.noise_floor(sample.fields, sample.stderr, sample.occupancy, surrogate.channels,
                                                wind_from) if sample.stderr is not None else None)
        out["open"] = judge.open_terrain(pred, sample.fields, to_model_frame(scene, wind_from), wind_from, speed, 0.5,
                                         10.0, 14.0, 100.0, surrogate.net.multiple)

    inflow = Inflow(speed, wind_from, z0=0.5, z_ref=10.0)  # the city scenarios' inflow
    solver = LbmpySolver(threads=cfd_threads)
    solver.kernels()  # compiled or loaded from the cache before timing the set-up
    t0 = time.perf_counter()
    sim = solver.prepare(scene, inflow)
    setup = time.perf_counter() - t0
    sim.run(20)  # warm-up: page faults, caches
    step_s, _ = _median_time(lambda: sim.run(cfd_steps), max(1, repeats))
    step_s /= cfd_steps
    sampled_s, _ = _median_time(lambda: sim.run(1, sample=True), 5)
    # As simulate.py makes the schedule: flow-throughs of the world domain's length; or the file's own.
    units = inflow.lattice_units(scene.dx, scene.extent[2])
    schedule = Schedule.from_flow_throughs(4, 2, 0.02, flow_through_steps(scene.extent[0], speed, units))
    total, n_samples = schedule.total_steps, schedule.n_samples
    out["cfd_schedule"] = "the dataset schedule [4, 2, 0.02] flow-throughs"
    if sample is not None:
        recorded = sample.attrs.get("schedule") or "{}"
        recorded = json_.loads(recorded) if isinstance(recorded, str) else recorded
        total = int(recorded.get("total_steps") or total)
        n_samples = int(recorded.get("n_samples") or n_samples)
        out["cfd_schedule"] = f"the file's schedule ({'converged' if sample.attrs.get('converged') == 1 else 'as run'})"
        out["cfd_file_wall_s"] = float(sample.attrs.get("wall_time_s", float("nan")))
    cells = float(np.prod(scene.shape))
    cfd_s = setup + total * step_s + n_samples * max(sampled_s - step_s, 0.0)
    out |= {"cfd_setup_s": setup, "cfd_step_s": step_s, "cfd_mlups": cells / step_s / 1e6,
            "cfd_sample_extra_s": max(sampled_s - step_s, 0.0), "cfd_schedule_steps": total,
            "cfd_samples": n_samples, "cfd_projected_s": cfd_s, "speedup": cfd_s / out["seconds"]}
    return out


def run_case(preset: str, kind: str, grid_name: str, repeats: int) -> dict[str, Any]:
    """One measurement in this process: ``kind`` in baseline / train / infer / predict."""
    import numpy as np
    import torch

    from windplan.model import PRESETS, FilmUNet, Surrogate, count_parameters

    grid = GRIDS[grid_name]
    out: dict[str, Any] = {"preset": preset, "kind": kind, "grid": "x".join(map(str, grid)),
                           "threads": torch.get_num_threads()}
    if kind == "baseline":
        conv = torch.nn.Conv3d(8, 8, 3, padding=1)
        x = torch.randn(1, 8, *grid)
        with torch.inference_mode():
            out["seconds"], out["all"] = _median_time(lambda: conv(x), repeats)
    else:
        torch.manual_seed(0)
        net = FilmUNet(**PRESETS[preset])
        out["params"] = count_parameters(net)
        surrogate = Surrogate(net, _stats(4.0, grid[2]), dx=4.0)
        scene = _scene(grid)
        sdf = scene.sdf()
        if kind == "infer":
            out["seconds"], out["all"] = _median_time(lambda: surrogate.predict_model_frame(sdf, 4.0), repeats)
        elif kind == "predict":
            out["seconds"], out["all"] = _median_time(lambda: surrogate.predict(scene, 4.0, 225.0), repeats)
        elif kind == "train":
            from windplan.model.module import SurrogateModule

            module = SurrogateModule(_stats(4.0, grid[2]).as_dict(), 4.0, **PRESETS[preset])
            module.train()
            opt = torch.optim.AdamW(module.parameters(), lr=1e-4)
            mgrid = tuple(-(-n // module.multiple) * module.multiple for n in grid)
            s = torch.from_numpy(np.pad(sdf, [(0, m - n) for n, m in zip(grid, mgrid)], mode="edge"))[None, None]
            fields = torch.randn(1, 4, *mgrid)
            fluid = (s > 0).float()
            speed = torch.tensor([4.0])

            def step() -> None:
                opt.zero_grad(set_to_none=True)
                loss = module._loss(module(s, speed), fields, fluid, speed)
                loss.backward()
                opt.step()

            out["seconds"], out["all"] = _median_time(step, repeats)
        else:
            raise ValueError(kind)
    out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return out


def _city(args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--case=city", "--repeats", str(args.repeats), "--city-checkpoint",
           args.city_checkpoint, "--cfd-steps", str(args.cfd_steps), "--cfd-threads", str(args.cfd_threads)]
    if args.city_cfd:
        cmd += ["--city-cfd", args.city_cfd]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="skip the paper-size network at 256 x 256 x 80")
    parser.add_argument("--repeats", type=argument(minimum=1, integer=True), default=3)
    parser.add_argument("--threads", type=argument(minimum=1, integer=True), default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--only-city", action="store_true", help="only the city model against its CFD")
    parser.add_argument("--city-checkpoint", default=str(CITY_CHECKPOINT))
    parser.add_argument("--cfd-steps", type=argument(minimum=1, integer=True), default=200, help="lbmpy steps per timed block in the city case")
    parser.add_argument("--cfd-threads", type=argument(minimum=1, integer=True), default=1, help="lbmpy threads in the city case")
    parser.add_argument("--city-cfd", default=None, help="a plan-size CFD shard to judge the city model against")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # preset:kind:grid, run by the parent process
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    if args.case == "city":
        print(json.dumps(run_city(args.city_checkpoint, args.repeats, args.cfd_steps, args.cfd_threads, args.city_cfd)))
        return
    if args.case:
        print(json.dumps(run_case(*args.case.split(":"), repeats=args.repeats)))
        return
    cases = [("conv", "baseline", "small"), ("conv", "baseline", "paper"),
             ("cpu_small", "train", "small"), ("cpu_small", "infer", "small"), ("cpu_small", "infer", "paper"),
             ("cpu_small", "predict", "paper"),
             ("paper", "train", "small"), ("paper", "infer", "small")]
    if not args.quick:
        cases.append(("paper", "infer", "paper"))
    if args.only_city:
        cases = [("conv", "baseline", "city")]
    else:
        cases.insert(2, ("conv", "baseline", "city"))
        cases.append(("cpu_small", "infer", "city"))
    print(f"load average before: {os.getloadavg()[0]:.2f}; cpu count {os.cpu_count()}")
    results = []
    for preset, kind, grid in cases:
        cmd = [sys.executable, __file__, f"--case={preset}:{kind}:{grid}", "--repeats",
               str(1 if preset == "paper" and grid == "paper" else args.repeats)]
        if args.threads:
            cmd += ["--threads", str(args.threads)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
        results.append(json.loads(proc.stdout.strip().splitlines()[-1]))
        r = results[-1]
        print(f"  {preset:9s} {kind:8s} {r['grid']:>10s}: {r['seconds']:8.3f} s (runs {[round(t, 2) for t in r['all']]}), "
              f"peak RSS {r['peak_rss_gb']:.2f} GB" + (f", {r['params'] / 1e6:.2f} M params" if "params" in r else ""),
              flush=True)
    city = _city(args)
    results.append(city)
    base = {r["grid"]: r["seconds"] for r in results if r["kind"] == "baseline"}
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    print("| network | case | grid | time [s] | x baseline conv | peak RSS [GB] |")
    print("|---|---|---|---|---|---|")
    for r in results:
        if r["kind"] != "baseline":
            ratio = f"{r['seconds'] / base[r['grid']]:.0f}" if r["grid"] in base else "n/a (no baseline at this grid)"
            print(f"| {r['preset']} | {r['kind']} | {r['grid']} | {r['seconds']:.3f} | {ratio} "
                  f"| {r['peak_rss_gb']:.2f} |")
    print(f"\ncity model ({city['model']}, {city['params'] / 1e6:.2f} M params) at {city['grid']}, "
          f"{city['threads']} torch threads: predict {city['seconds']:.2f} s (runs {[round(t, 2) for t in city['all']]})")
    print(f"lbmpy on the same tile and wind, {city['cfd_threads']} thread(s): set-up {city['cfd_setup_s']:.1f} s, "
          f"{city['cfd_step_s'] * 1e3:.1f} ms per step ({city['cfd_mlups']:.1f} MLUPS), +{city['cfd_sample_extra_s'] * 1e3:.1f} "
          f"ms per sampled step; {city['cfd_schedule']}: {city['cfd_schedule_steps']} steps and {city['cfd_samples']} "
          f"samples project to {city['cfd_projected_s']:.0f} s" + (f" (the file records {city['cfd_file_wall_s']:.0f} s)"
                                                                   if "cfd_file_wall_s" in city else ""))
    if "errors" in city:
        e, f, o = city["errors"], city["noise_floor"] or {}, city["open"]
        print(f"against {city['cfd_file']}: nl2 {100 * e['nl2']:.1f} % (u {100 * e['nl2_u']:.1f}, v {100 * e['nl2_v']:.1f}, "
              f"w {100 * e['nl2_w']:.1f}, k {100 * e['nl2_k']:.1f} %); the file's noise floor "
              + (f"{100 * f['nl2']:.1f} % (k {100 * f['nl2_k']:.1f} %)" if f else "unknown (schema v1)")
              + f"; open upstream u {100 * o['surrogate_u_open']:+.1f} % off the log law (the CFD {100 * o['cfd_u_open']:+.1f} %),"
              f" stride peak {o['surrogate_peak']:.2f} (the CFD {o['cfd_peak']:.2f})")
    print(f"goal: surrogate >= 1000x faster than that CFD: {city['speedup']:.0f}x "
          f"({'met' if city['speedup'] >= 1000 else 'NOT met'})")
    if args.only_city:
        return
    for grid, kind in (("64x64x24", "train"), ("64x64x24", "infer"), ("256x256x80", "infer")):
        pair = {r["preset"]: r["seconds"] for r in results if r["grid"] == grid and r["kind"] == kind}
        if len(pair) == 2:
            print(f"paper / cpu_small, {kind} at {grid}: {pair['paper'] / pair['cpu_small']:.1f}x")
    goal = next(r for r in results if r["preset"] == "cpu_small" and r["kind"] == "infer" and r["grid"] == "256x256x80")
    print(f"goal: cpu_small inference at 256x256x80 <= 10 s: {goal['seconds']:.2f} s "
          f"({'met' if goal['seconds'] <= 10 else 'NOT met'})")


if __name__ == "__main__":
    main()
