"""Benchmark: windplan's exact planner against scikit-image ``MCP_Geometric``, side by side.

Field: smooth noise rescaled to 1-4 x w0 (w0 = 1) plus random
box obstacles over about 14 % of the cells, 26-connected, corner to corner near the floor.
Obstacles are ``+inf`` (impassable, what :func:`windplan.challenge.flight_challenge` gives
buildings); ``--obstacle-cost 1e6`` gives finite obstacles instead (what
scikit-image needs to cross them).

Run::

    python bench/planner.py                  # 64x64x20, 128x128x40, 256x256x80, every method
    python bench/planner.py --sizes 256 --repeat 3 --methods bidir
    python bench/planner.py --first-call     # also time a fresh process's first call (numba cache)

Wall time is the figure of merit (``bidir`` runs its two halves on two threads); CPU time sums
all threads. On a machine shared with other jobs the wall times of both sides grow with the
load average, which is printed first.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy import ndimage

from windplan.checks import ArgumentParser, argument

SHAPES = {64: (64, 64, 20), 128: (128, 128, 40), 256: (256, 256, 80)}


def bench_field(shape: tuple[int, int, int], seed: int = 0, obstacle_cost: float = np.inf) -> np.ndarray:
    """Smooth noise in [1, 4] plus axis-aligned box obstacles on about 14 % of the cells."""
    rng = np.random.default_rng(seed)
    noise = ndimage.gaussian_filter(rng.standard_normal(shape), sigma=max(1.0, shape[0] / 32))
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    cost = 1.0 + 3.0 * noise
    solid = np.zeros(shape, bool)
    n_cells = solid.size
    while solid.mean() < 0.14:
        size = rng.integers(2, max(3, shape[0] // 10), size=2)
        x0 = rng.integers(0, shape[0] - size[0])
        y0 = rng.integers(0, shape[1] - size[1])
        top = rng.integers(shape[2] // 4, shape[2] + 1)
        solid[x0 : x0 + size[0], y0 : y0 + size[1], :top] = True
    # keep the two corners free
    for i, j in ((1, 1), (shape[0] - 2, shape[1] - 2)):
        solid[max(0, i - 2) : i + 3, max(0, j - 2) : j + 3, :3] = False
    cost[solid] = obstacle_cost
    assert solid.sum() / n_cells > 0.13
    return cost


def endpoints(shape: tuple[int, int, int]) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    return (1, 1, 1), (shape[0] - 2, shape[1] - 2, 1)


METHODS = ("bidir", "bucket", "astar")


def run_windplan(cost: np.ndarray, s: tuple[int, int, int], g: tuple[int, int, int], method: str = "auto"):
    """``(wall [s], CPU [s] of all threads, PathResult)`` of one ``find_path`` call."""
    from windplan.planning import find_path

    t0, c0 = time.perf_counter(), time.process_time()
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0, method=method)  # type: ignore[arg-type]
    return time.perf_counter() - t0, time.process_time() - c0, res


def run_skimage(cost: np.ndarray, s: tuple[int, int, int], g: tuple[int, int, int]):
    """``(wall [s], CPU [s], optimum)`` of ``MCP_Geometric`` with its traceback."""
    from skimage.graph import MCP_Geometric

    t0, c0 = time.perf_counter(), time.process_time()
    mcp = MCP_Geometric(cost)
    cum, _ = mcp.find_costs(starts=[s], ends=[g])
    mcp.traceback(g)
    return time.perf_counter() - t0, time.process_time() - c0, float(cum[g])


def first_call(size: int, obstacle_cost: float) -> None:
    """Time the first call in a fresh interpreter (numba loads its cache; no compile if warm)."""
    t0 = time.perf_counter()
    from windplan.planning import find_path

    t1 = time.perf_counter()
    cost = bench_field(SHAPES[size], obstacle_cost=obstacle_cost)
    s, g = endpoints(cost.shape)
    t2 = time.perf_counter()
    res = find_path(cost, np.add(s, 0.5), np.add(g, 0.5), dx=1.0)
    t3 = time.perf_counter()
    print(f"fresh process, {SHAPES[size]}: import {t1 - t0:.2f} s, first find_path {t3 - t2:.2f} s ({res.method})")


def _obstacle_cost(text: str) -> float:
    """The cost inside buildings: ``inf`` (impassable) or a finite number >= 1 (the cheapest cell's cost)."""
    return math.inf if text.strip().lower() in ("inf", "+inf") else argument(minimum=1)(text)


def main() -> None:
    ap = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256], choices=sorted(SHAPES))
    ap.add_argument("--repeat", type=argument(minimum=1, integer=True), default=1, help="best of this many runs per method (by wall time)")
    ap.add_argument("--obstacle-cost", type=_obstacle_cost, default=np.inf)
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--first-call", action="store_true", help="also time a fresh process's first call")
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)  # the fresh process itself
    args = ap.parse_args()
    if args.child is not None:
        first_call(args.child, args.obstacle_cost)
        return

    # warm the numba functions (compile or load the cache) outside the timings
    warm = bench_field((16, 16, 8))
    for method in args.methods:
        run_windplan(warm, (1, 1, 1), (14, 14, 1), method)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPUs, load average {load:.1f}; best of {args.repeat} by wall time; "
          "CPU = all threads; speed-up = skimage wall / wall")
    print(f"{'grid':>12} {'method':>8} {'wall [s]':>9} {'CPU [s]':>8} {'speed-up':>9} {'settled':>8}  optimum")
    for size in args.sizes:
        shape = SHAPES[size]
        cost = bench_field(shape, obstacle_cost=args.obstacle_cost)
        s, g = endpoints(shape)
        theirs, ours = [], {m: [] for m in args.methods}
        for _ in range(args.repeat):  # interleaved, so that load changes hit every method alike
            theirs.append(run_skimage(cost, s, g))
            for method in args.methods:
                ours[method].append(run_windplan(cost, s, g, method))
        t_sk, c_sk, sk_cost = min(theirs)
        grid = "x".join(map(str, shape))
        print(f"{grid:>12} {'skimage':>8} {t_sk:9.3f} {c_sk:8.3f} {1.0:8.1f}x {'':>8}  {sk_cost:.10g}")
        for method, runs in ours.items():
            t, c, res = min(runs, key=lambda r: r[0])
            for _, _, r in runs:
                rel = abs(r.cost - sk_cost) / sk_cost
                assert rel < 1e-9, f"{method}: optimum differs, {r.cost!r} vs skimage {sk_cost!r} (rel {rel:.2e})"
            print(
                f"{grid:>12} {res.method:>8} {t:9.3f} {c:8.3f} {t_sk / t:8.1f}x {res.settled / cost.size:8.0%}  "
                f"{res.cost:.10g} (rel diff {abs(res.cost - sk_cost) / sk_cost:.1e})"
            )
    if args.first_call:
        for size in args.sizes:
            cmd = [sys.executable, os.path.abspath(__file__), "--child", str(size), "--obstacle-cost", str(args.obstacle_cost)]
            print(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip())


if __name__ == "__main__":
    main()
