"""Training throughput of the surrogate on this machine: the shipped training configs, old settings and new.

    python bench/training.py --data /path/to/shards                  # experiment=tunnel, 2 epochs x 2 rounds each
    python bench/training.py --data /path/to/shards --experiment city --epochs 1 --rounds 1
    python bench/training.py --network-only                          # no data: the network's own step only
    python bench/training.py --data /path/to/shards --decompose      # + the new settings with torch's threads

Two measurements, each of ``old`` and ``new`` in this one process, alternated round by round (the CPU is
shared: alternation gives both the same load, and every result is also a ratio to the other):

1. **The network alone**: forward, masked loss, backward and AdamW on random inputs of the experiment's
   grid and batch size, for its network and for the twice-as-wide ``cpu_medium``. Samples per second,
   and the achieved GFLOP/s (the convolution and matrix FLOPs of one step, counted by
   ``torch.utils.flop_counter.FlopCounterMode``; elementwise work is not counted).
2. **Real epochs** of ``python train.py experiment=<experiment>`` through :func:`windplan.tasks.train.run`
   on ``--data`` (CSV logger, no test pass): wall time of every epoch (training steps, validation,
   checkpoints, logging: everything between two epoch starts) and of the set-up before the first
   (indexing, statistics, the cache). ``old`` is the experiment as it trained before this benchmark
   existed (``data.cache=none model.channels_last=false threads=null``); ``new`` is the experiment as it
   ships now.

The peak it compares to comes from ``/proc/cpuinfo``: cores x clock x 32 fp32 FLOP per cycle (two
256-bit FMA pipes x 8 lanes x 2; AVX-512 on AMD Zen 4 runs as two 256-bit halves, so the same), and a
measured ceiling: a 2048^3 fp32 matrix product at the same thread count.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch

from windplan.checks import ArgumentParser, argument

#: Settings of the experiments before this benchmark (streaming gzip reads, torch's threads, contiguous layout).
OLD = ["data.cache=none", "model.channels_last=false", "threads=null"]
#: With ``--decompose``, the new settings but torch's threads: what the cache and the layout give alone.
NEW_TORCH_THREADS = ["threads=null"]
VARIANTS = ("old", "new")


def cpu_peak() -> dict[str, Any]:
    """Cores, clock and flags from ``/proc/cpuinfo`` and the fp32 FMA peak derived from them."""
    info: dict[str, Any] = {"cores": len(os.sched_getaffinity(0)), "model": "unknown", "mhz": float("nan"), "flags": []}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if key == "model name":
            info["model"] = value
        elif key == "cpu MHz":
            info["mhz"] = float(value)
        elif key == "flags":
            info["flags"] = [f for f in ("avx2", "fma", "avx512f", "avx512_bf16") if f in value.split()]
    per_cycle = 32 if {"avx2", "fma"} <= set(info["flags"]) else 8
    info["flop_per_cycle"] = per_cycle
    info["peak_gflops"] = info["cores"] * info["mhz"] / 1e3 * per_cycle
    return info


def matmul_ceiling(threads: int, n: int = 2048, repeats: int = 3) -> float:
    """GFLOP/s of an ``n^3`` fp32 matrix product on ``threads`` threads (best of ``repeats``)."""
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    torch.set_num_threads(old)
    return 2 * n**3 / best / 1e9


def _stats(dx: float, nz: int) -> Any:
    from windplan.data.stats import NormStats

    return NormStats(mean=[3.0, 0.0, 0.0, 0.5], std=[1.5, 0.5, 0.3, 0.6], sdf_scale=0.5, height_scale=nz * dx,
                     speed_scale=6.5, speed_min=0.5, speed_max=6.5, n_samples=1)


def network_step(width: int, depth: int, grid: tuple[int, int, int], batch: int, channels_last: bool,
                 dx: float) -> tuple[Any, float]:
    """A closure running one training step of a fresh network, and the FLOPs of that step."""
    from torch.utils.flop_counter import FlopCounterMode

    from windplan.model.module import SurrogateModule

    torch.manual_seed(0)
    module = SurrogateModule(_stats(dx, grid[2]).as_dict(), dx, width=width, depth=depth, emb_dim=32,
                             channels_last=channels_last)
    module.train()
    opt = torch.optim.AdamW(module.parameters(), lr=1e-4)
    sdf = torch.rand(batch, 1, *grid) * 2 - 0.5
    fields = torch.randn(batch, 4, *grid)
    fluid = (sdf > 0).float()
    speed = torch.rand(batch) * 5 + 1

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        module._loss(module(sdf, speed), fields, fluid, speed).backward()
        opt.step()

    with FlopCounterMode(display=False) as counter:
        step()
    return step, float(counter.get_total_flops())


def forward_flops(width: int, depth: int, grid: tuple[int, int, int], dx: float) -> float:
    """FLOPs of one sample's forward pass (validation)."""
    from torch.utils.flop_counter import FlopCounterMode

    from windplan.model.module import SurrogateModule

    module = SurrogateModule(_stats(dx, grid[2]).as_dict(), dx, width=width, depth=depth, emb_dim=32).eval()
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        module(torch.rand(1, 1, *grid), torch.tensor([3.0]))
    return float(counter.get_total_flops())


def bench_network(cfg: Any, threads_new: int | None, rounds: int, steps: int) -> list[dict[str, Any]]:
    """Network-only steps, old (contiguous, torch's threads) and new (channels_last, ``threads_new``)."""
    grid = tuple(int(n) for n in (cfg.data.grid or _grid_of(cfg)))
    batch, dx = int(cfg.data.batch_size), float(cfg.data.dx or 1.0)
    default_threads = torch.get_num_threads()
    rows = []
    for width in sorted({int(cfg.model.width), 16}):
        depth = int(cfg.model.depth)
        cases = {"old": (False, default_threads), "new": (True, threads_new or default_threads)}
        closures = {name: network_step(width, depth, grid, batch, cl, dx) for name, (cl, _) in cases.items()}
        times: dict[str, list[float]] = {name: [] for name in cases}
        for name, (fn, _) in closures.items():
            torch.set_num_threads(cases[name][1])
            fn()  # warm-up: oneDNN picks its kernels
        for _ in range(rounds):
            for name, (fn, _) in closures.items():
                torch.set_num_threads(cases[name][1])
                t0 = time.perf_counter()
                for _ in range(steps):
                    fn()
                times[name].append((time.perf_counter() - t0) / steps)
        torch.set_num_threads(default_threads)
        for name in cases:
            t = statistics.median(times[name])
            flops = closures[name][1]
            rows.append({"width": width, "variant": name, "channels_last": cases[name][0], "threads": cases[name][1],
                         "step_s": t, "runs": times[name], "samples_per_s": batch / t, "gflops": flops / t / 1e9,
                         "gflop_per_step": flops / 1e9, "batch": batch, "grid": grid})
    return rows


def _grid_of(cfg: Any) -> tuple[int, int, int]:
    """The training grid of the experiment: its data's largest sample padded to the network's multiple."""
    from windplan.data.datamodule import ShardDataModule

    dm = ShardDataModule(cfg.data.data_dir, multiple=2 ** (int(cfg.model.depth) - 1), dx=cfg.data.dx,
                         check_finite=False, val=cfg.data.val, test=cfg.data.test,
                         heldout_families=cfg.data.heldout_families)
    dm.prepare_split()
    return dm.grid  # type: ignore[return-value]


class EpochClock(L.Callback):
    """Wall time of every epoch (start to next start, or to the end of fit) and where it went: the training
    steps (forward, loss, backward, optimiser: batch start to batch end), validation (its loop, data
    included), and the rest (waiting for training batches, logging, checkpoints, Lightning's own work).
    The run's config adds it as ``callbacks.epoch_clock``; :attr:`last` is the latest one made."""

    last: EpochClock | None = None

    def __init__(self) -> None:
        self.starts: list[float] = []
        self.end = float("nan")
        self.step_s = 0.0
        self.val_s = 0.0
        self._t = 0.0
        EpochClock.last = self

    def on_train_epoch_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self.starts.append(time.perf_counter())

    def on_train_batch_start(self, trainer: L.Trainer, module: L.LightningModule, batch: Any, batch_idx: int) -> None:
        self._t = time.perf_counter()

    def on_train_batch_end(self, trainer: L.Trainer, module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        self.step_s += time.perf_counter() - self._t

    def on_validation_start(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self._v = time.perf_counter()

    def on_validation_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if not trainer.sanity_checking:
            self.val_s += time.perf_counter() - self._v

    def on_fit_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        self.end = time.perf_counter()

    def epochs(self) -> list[float]:
        return [b - a for a, b in zip(self.starts, [*self.starts[1:], self.end])]


def bench_epochs(overrides: list[str], data: Path, epochs: int, rounds: int,
                 variants: tuple[str, ...] = VARIANTS) -> list[dict[str, Any]]:
    """Real epochs of ``train.py`` with ``overrides``, the ``variants`` alternated ``rounds`` times."""
    from windplan.tasks import compose
    from windplan.tasks.train import run

    rows = []
    default_threads = torch.get_num_threads()
    for r in range(rounds):
        for name in variants:
            with tempfile.TemporaryDirectory(prefix="bench-training-") as tmp:
                extra = {"old": OLD, "new": [], "new, torch's threads": NEW_TORCH_THREADS}[name]
                cfg = compose("train", [*overrides, f"data.data_dir={data}", f"paths.output_dir={tmp}", "logger=csv",
                                        "test_after_fit=false", f"trainer.max_epochs={epochs}",
                                        "trainer.max_time=null", "callbacks.progress_bar.refresh_rate=0",
                                        "+callbacks.epoch_clock._target_=__main__.EpochClock", *extra])
                torch.set_num_threads(default_threads)  # each run sets its own (threads=null leaves this)
                t0 = time.perf_counter()
                run(cfg)
                clock = EpochClock.last
                threads = torch.get_num_threads()
                epoch_s = clock.epochs()
                rows.append({"variant": name, "round": r, "setup_s": clock.starts[0] - t0, "epoch_s": epoch_s,
                             "threads": threads, "total_s": time.perf_counter() - t0, "steps_s": clock.step_s,
                             "val_s": clock.val_s, "other_s": sum(epoch_s) - clock.step_s - clock.val_s})
                print(f"  round {r} {name}: set-up {rows[-1]['setup_s']:.1f} s, epochs "
                      f"{[round(e, 1) for e in epoch_s]} s ({threads} threads; in all epochs: training steps "
                      f"{clock.step_s:.1f} s, validation {clock.val_s:.1f} s, the rest {rows[-1]['other_s']:.1f} s)",
                      flush=True)
    torch.set_num_threads(default_threads)
    return rows


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, help="directory of shards for the real epochs (the experiment's dx)")
    parser.add_argument("--experiment", default="tunnel", help="conf/experiment/<name>.yaml (default tunnel)")
    parser.add_argument("--epochs", type=argument(minimum=1, integer=True), default=2, help="epochs per run (default 2)")
    parser.add_argument("--rounds", type=argument(minimum=1, integer=True), default=2, help="old/new alternations (default 2)")
    parser.add_argument("--steps", type=argument(minimum=1, integer=True), default=3, help="network-only steps per timed block (default 3)")
    parser.add_argument("--network-only", action="store_true", help="skip the real epochs (no data needed)")
    parser.add_argument("--grid", type=argument(minimum=1, integer=True), nargs=3, help="network-only grid without --data (default the tunnel's)")
    parser.add_argument("--decompose", action="store_true",
                        help="also run the new settings with torch's threads (the cache and layout alone)")
    args = parser.parse_args()
    if not args.network_only and (args.data is None or not args.data.is_dir()):
        sys.exit(f"error: --data {args.data} is not a directory of shards (or pass --network-only)")
    from windplan.tasks import compose

    overrides = [f"experiment={args.experiment}"]
    cfg = compose("train", [*overrides, "paths.output_dir=unused", *([f"data.data_dir={args.data}"] if args.data else [])])
    if args.network_only or args.data is None:
        cfg.data.grid = list(args.grid or (40, 24, 24))
    threads_new = cfg.get("threads")
    peak = cpu_peak()
    print(f"load average before: {os.getloadavg()[0]:.2f}; {peak['cores']} cores, {peak['model']}, "
          f"{peak['mhz']:.0f} MHz, flags {' '.join(peak['flags'])}")
    print(f"fp32 peak: {peak['cores']} cores x {peak['mhz'] / 1e3:.2f} GHz x {peak['flop_per_cycle']} FLOP/cycle "
          f"= {peak['peak_gflops']:.0f} GFLOP/s; measured ceiling (2048^3 matmul): "
          f"{matmul_ceiling(peak['cores']):.0f} GFLOP/s on {peak['cores']} threads, {matmul_ceiling(1):.0f} on 1")
    net = bench_network(cfg, threads_new, args.rounds * 2, args.steps)
    print(f"\nnetwork alone, experiment={args.experiment}, batch {net[0]['batch']} at {'x'.join(map(str, net[0]['grid']))}:")
    print("| width | variant | layout | threads | GFLOP/step | step [s] | samples/s | GFLOP/s | % of peak | x old |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row in net:
        old = next(r for r in net if r["width"] == row["width"] and r["variant"] == "old")
        print(f"| {row['width']} | {row['variant']} | {'channels_last_3d' if row['channels_last'] else 'contiguous'} "
              f"| {row['threads']} | {row['gflop_per_step']:.2f} | {row['step_s']:.3f} | {row['samples_per_s']:.2f} "
              f"| {row['gflops']:.1f} | {100 * row['gflops'] / peak['peak_gflops']:.0f} % "
              f"| {old['step_s'] / row['step_s']:.2f} |")
    if args.network_only:
        print(f"load average after: {os.getloadavg()[0]:.2f}")
        return
    print(f"\nreal epochs of python train.py experiment={args.experiment} on {args.data} "
          f"({args.epochs} epochs x {args.rounds} rounds per variant):")
    variants = (*VARIANTS, "new, torch's threads") if args.decompose else VARIANTS
    rows = bench_epochs(overrides, args.data, args.epochs, args.rounds, variants)
    from windplan.data.datamodule import ShardDataModule

    dm = ShardDataModule(args.data, multiple=2 ** (int(cfg.model.depth) - 1), dx=cfg.data.dx, check_finite=False,
                         val=cfg.data.val, test=cfg.data.test, seed=cfg.data.seed,
                         heldout_families=cfg.data.heldout_families, heldout_geometries=cfg.data.heldout_geometries)
    dm.prepare_split()
    n_train, n_val = len(dm.split["train"]), len(dm.split["val"])
    step = next(r for r in net if r["width"] == int(cfg.model.width) and r["variant"] == "new")
    flops = n_train * step["gflop_per_step"] / step["batch"] + n_val * forward_flops(
        int(cfg.model.width), int(cfg.model.depth), dm.grid, float(dm.dx)) / 1e9  # type: ignore[arg-type]
    print(f"\n{n_train} training and {n_val} validation samples per epoch at {'x'.join(map(str, dm.grid))}, "
          f"{flops:.0f} GFLOP per epoch")
    print("| variant | threads | set-up [s] | epoch [s] (median) | all epochs [s] | steps / validation / rest [%] "
          "| train samples/s | GFLOP/s | x old |")
    print("|---|---|---|---|---|---|---|---|---|")
    med = {v: statistics.median([e for r in rows if r["variant"] == v for e in r["epoch_s"]]) for v in variants}
    for v in variants:
        mine = [r for r in rows if r["variant"] == v]
        total = sum(sum(r["epoch_s"]) for r in mine)
        share = " / ".join(f"{100 * sum(r[k] for r in mine) / total:.0f}" for k in ("steps_s", "val_s", "other_s"))
        print(f"| {v} | {mine[0]['threads']} | {statistics.median([r['setup_s'] for r in mine]):.1f} | {med[v]:.1f} "
              f"| {[round(e, 1) for r in mine for e in r['epoch_s']]} | {share} | {n_train / med[v]:.2f} "
              f"| {flops / med[v]:.1f} | {med['old'] / med[v]:.2f} |")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"goal: epochs >= 3x faster than old: {med['old'] / med['new']:.2f}x "
          f"({'met' if med['old'] / med['new'] >= 3 else 'NOT met'})")


if __name__ == "__main__":
    main()
