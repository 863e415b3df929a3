"""Speed and memory of the FiLM U-Net surrogate on this machine.

    python bench/model.py --quick          # skips the paper-size network at 256 x 256 x 80 (~100 s)
    python bench/model.py                  # everything
    python bench/model.py --threads 1 --repeats 5

Cases (batch 1, fp32, CPU): a training step (forward, masked loss, backward, AdamW) at
64 x 64 x 24; inference through :meth:`Surrogate.predict_model_frame` (padding included) at
64 x 64 x 24 and 256 x 256 x 80; and for ``cpu_small`` the planner's full
:meth:`Surrogate.predict` at 256 x 256 x 80 with a wind from 225 deg (rotation, signed
distance, network, rotation back). Each case runs in its own process so that its peak
resident memory is its own. The CPU may be shared: every time is the median of
``--repeats`` runs after a warm-up, and every case is also given as a ratio to a baseline
measured in the same run (one 8 -> 8 channel 3x3x3 convolution over the same grid), which
cancels most of the machine's load.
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
from typing import Any

GRIDS = {"small": (64, 64, 24), "paper": (256, 256, 80)}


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="skip the paper-size network at 256 x 256 x 80")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # preset:kind:grid, run by the parent process
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    if args.case:
        print(json.dumps(run_case(*args.case.split(":"), repeats=args.repeats)))
        return
    cases = [("conv", "baseline", "small"), ("conv", "baseline", "paper"),
             ("cpu_small", "train", "small"), ("cpu_small", "infer", "small"), ("cpu_small", "infer", "paper"),
             ("cpu_small", "predict", "paper"),
             ("paper", "train", "small"), ("paper", "infer", "small")]
    if not args.quick:
        cases.append(("paper", "infer", "paper"))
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
    base = {r["grid"]: r["seconds"] for r in results if r["kind"] == "baseline"}
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    print("| network | case | grid | time [s] | x baseline conv | peak RSS [GB] |")
    print("|---|---|---|---|---|---|")
    for r in results:
        if r["kind"] != "baseline":
            print(f"| {r['preset']} | {r['kind']} | {r['grid']} | {r['seconds']:.3f} | {r['seconds'] / base[r['grid']]:.0f} "
                  f"| {r['peak_rss_gb']:.2f} |")
    for grid, kind in (("64x64x24", "train"), ("64x64x24", "infer"), ("256x256x80", "infer")):
        pair = {r["preset"]: r["seconds"] for r in results if r["grid"] == grid and r["kind"] == kind}
        if len(pair) == 2:
            print(f"paper / cpu_small, {kind} at {grid}: {pair['paper'] / pair['cpu_small']:.1f}x")
    goal = next(r for r in results if r["preset"] == "cpu_small" and r["kind"] == "infer" and r["grid"] == "256x256x80")
    print(f"goal: cpu_small inference at 256x256x80 <= 10 s: {goal['seconds']:.2f} s "
          f"({'met' if goal['seconds'] <= 10 else 'NOT met'})")


if __name__ == "__main__":
    main()
