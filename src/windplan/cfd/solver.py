"""The engine-neutral interface of the CFD stage: :class:`Solver`, :class:`FlowResult` (engines by name:
:func:`windplan.cfd.engines.make_solver`).

Every engine solves in the *model frame* (the scene rotated so the wind enters at ``x = 0``
along ``+x``, :func:`windplan.geometry.rotation.to_model_frame`) and hands back fields in the
*world frame* of the input scene (:func:`windplan.geometry.rotation.fields_to_world`).

Solid cells are masked with **0** in every channel of :attr:`FlowResult.fields`: the no-slip
value of velocity and TKE, and a value a training loss can digest (NaN would poison it).
Use :attr:`FlowResult.solid` to tell them apart from fluid cells at rest. Values the engines
keep on boundary nodes are never physical and never reach the output.

Every run also measures the sampling error of its averages (:mod:`windplan.cfd.convergence`):
:attr:`FlowResult.stderr` holds the standard error of each channel and :attr:`FlowResult.averaging`
the start-up and averaging lengths, the relative errors and, for a schedule with ``converge``,
whether the targets were met. A run that reaches its cap unconverged is stable but flagged
(``averaging.converged`` False, with the reason); its caller keeps or rejects it as the
schedule says (``converge.on_unconverged``).

A physically unstable run does not raise: it returns a :class:`FlowResult` whose
``diagnostics.stable`` is False with the reason, and whose fields are all NaN so that nothing
downstream can use them by accident. Callers must reject such results (``result.stable``).
An engine that fails (an exception inside a kernel, out of memory) raises
:class:`~windplan.cfd.errors.EngineFailure` instead: that says nothing about the sample, so it
must never be recorded as a rejection.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from windplan.cfd.convergence import BatchMeans, BatchStatistics, mser_truncation
from windplan.cfd.errors import CfdError, EngineFailure
from windplan.cfd.inflow import Inflow
from windplan.cfd.schedule import Convergence, Schedule, flow_through_steps
from windplan.cfd.units import LatticeUnits
from windplan.conventions import FIELD_CHANNELS
from windplan.geometry.rotation import fields_to_world, to_model_frame, variances_to_world
from windplan.geometry.scene import Scene

Progress = Callable[[int, int], None]
"""Called as ``progress(step, total_steps)`` while a run advances."""


@dataclass
class Diagnostics:
    """What happened in one simulation.

    Attributes
    ----------
    engine
        Engine name (``lbmpy``...).
    steps
        Time steps actually run (fewer than scheduled when the run went unstable).
    wall_time_s
        Wall-clock time of the time stepping [s], averaging and checks included, set-up excluded.
    setup_time_s
        Wall-clock time of kernel loading/compilation and boundary set-up [s].
    mlups
        Million lattice-cell updates per second of wall time (all cells of the grid).
    stable
        False when an instability was detected.
    reason
        ``"stable"`` or why the run was rejected.
    density_min, density_max
        Extreme lattice densities over fluid cells seen at the checks.
    peak_lattice_velocity
        Largest lattice speed |u| [cells/step] over fluid cells seen at the checks.
    samples
        Number of samples in the time averages.
    units
        :meth:`LatticeUnits.summary` of the run.
    density_history
        ``(step, mean fluid density)`` at every check: the density drift.
    extra
        Engine-specific details (options, kernel target, thread count...).
    """

    engine: str
    steps: int = 0
    wall_time_s: float = 0.0
    setup_time_s: float = 0.0
    mlups: float = 0.0
    stable: bool = True
    reason: str = "stable"
    density_min: float = 1.0
    density_max: float = 1.0
    peak_lattice_velocity: float = 0.0
    samples: int = 0
    units: dict[str, float] = field(default_factory=dict)
    density_history: list[tuple[int, float]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        """``"stable"`` or ``"unstable: <reason>"``."""
        return "stable" if self.stable else f"unstable: {self.reason}"

    @property
    def density_drift(self) -> float:
        """Change of the mean fluid density between the first and the last check."""
        if len(self.density_history) < 2:
            return 0.0
        return float(self.density_history[-1][1] - self.density_history[0][1])

    def as_dict(self) -> dict[str, Any]:
        """Plain data for logs and JSON."""
        out = asdict(self)
        out["verdict"] = self.verdict
        out["density_drift"] = self.density_drift
        return out


#: Batches the sampling error of a fixed schedule rests on (``B`` to ``2 B``).
FIXED_SCHEDULE_BATCHES: int = 16


@dataclass
class Averaging:
    """How a run's time averages were taken, and how good they are.

    Attributes
    ----------
    mode
        ``"fixed"`` (the schedule's window) or ``"converge"`` (until the targets were met).
    startup_steps
        Steps before the first averaged sample's batch (the start-up; detected in ``converge`` mode).
    averaging_steps
        Steps covered by the averages.
    steps_per_flow_through
        Steps for the reference speed to cross the domain (turns the two above into flow-throughs).
    samples, batches
        Samples in the averages and the batches their errors rest on.
    relative_error
        Channel -> relative sampling error ``||se|| / ||mean||`` over the fluid.
    converged
        ``converge`` mode: whether every target was met (None for a fixed schedule).
    reason
        Why averaging stopped (targets met, the cap, the fixed window).
    """

    mode: str
    startup_steps: int
    averaging_steps: int
    steps_per_flow_through: float
    samples: int
    batches: int
    relative_error: dict[str, float]
    converged: bool | None
    reason: str

    @property
    def startup_flow_throughs(self) -> float:
        return self.startup_steps / self.steps_per_flow_through

    @property
    def averaging_flow_throughs(self) -> float:
        return self.averaging_steps / self.steps_per_flow_through

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["startup_flow_throughs"] = round(self.startup_flow_throughs, 3)
        out["averaging_flow_throughs"] = round(self.averaging_flow_throughs, 3)
        out["relative_error"] = {k: float(v) for k, v in self.relative_error.items()}
        return out


@dataclass
class FlowResult:
    """Time-averaged flow over a scene, in the world frame of that scene.

    Attributes
    ----------
    fields
        float32 ``(4, nx, ny, nz)`` in the order of :data:`windplan.conventions.FIELD_CHANNELS`:
        mean u, v, w [m/s, world frame] and TKE k [m^2/s^2]. 0 in solid cells; all NaN when
        the run was unstable.
    scene
        The (world-frame) scene the flow was computed over.
    inflow
        The incident wind.
    schedule
        The schedule that was asked for.
    diagnostics
        Steps, timing, stability verdict and lattice statistics.
    stderr
        float32 ``(4, nx, ny, nz)``: the standard error of each channel of ``fields`` [its unit],
        world frame, 0 in solid cells; None for unstable runs and still air.
    averaging
        How the averages were taken and their relative sampling errors (None when unstable).
    """

    fields: np.ndarray
    scene: Scene
    inflow: Inflow
    schedule: Schedule
    diagnostics: Diagnostics
    stderr: np.ndarray | None = None
    averaging: Averaging | None = None

    @property
    def stable(self) -> bool:
        return self.diagnostics.stable

    @property
    def solid(self) -> np.ndarray:
        """Boolean ``(nx, ny, nz)``: the masked building cells."""
        return self.scene.occupancy

    def channel(self, name: str) -> np.ndarray:
        """One channel (``u``, ``v``, ``w`` or ``k``), shape ``(nx, ny, nz)``."""
        try:
            return self.fields[FIELD_CHANNELS.index(name)]
        except ValueError:
            raise CfdError(f"unknown channel {name!r}; channels are {FIELD_CHANNELS}") from None

    @property
    def u(self) -> np.ndarray:
        return self.fields[0]

    @property
    def v(self) -> np.ndarray:
        return self.fields[1]

    @property
    def w(self) -> np.ndarray:
        return self.fields[2]

    @property
    def k(self) -> np.ndarray:
        return self.fields[3]


@runtime_checkable
class Solver(Protocol):
    """A Lattice-Boltzmann engine: scene + wind + schedule -> time-averaged flow."""

    name: str

    def solve(self, scene: Scene, inflow: Inflow, schedule: Schedule, seed: int = 0,
              progress: Progress | None = None) -> FlowResult:
        """Simulate the wind ``inflow`` over ``scene`` (world frame) following ``schedule``.

        ``seed`` fixes the small random perturbation of the initial field. Bad inputs raise
        :class:`~windplan.cfd.errors.CfdError`; instability never raises, an engine failure raises
        :class:`~windplan.cfd.errors.EngineFailure` (see the module doc).
        """
        ...


# --- helpers shared by the engines ---------------------------------------------------------
def model_scene_for(scene: Scene, inflow: Inflow) -> Scene:
    """The scene in the model frame of ``inflow`` (the wind enters at ``x = 0`` along ``+x``)."""
    if not isinstance(scene, Scene):
        raise CfdError(f"scene must be a windplan.geometry.Scene, got {type(scene).__name__}")
    if not isinstance(inflow, Inflow):
        raise CfdError(f"inflow must be a windplan.cfd.Inflow, got {type(inflow).__name__}")
    return to_model_frame(scene, inflow.wind_from_deg)


def check_model_domain(model_scene: Scene, buffer_cells: int, inlet_clearance: int = 1, min_free_cells: int = 4) -> None:
    """Refuse model-frame geometry the inlet and outlet treatments cannot handle.

    Raises :class:`CfdError` when the grid has fewer than ``buffer_cells + min_free_cells``
    cells along x, when a building lies in the outlet buffer (the last ``buffer_cells``
    planes), or when a building touches the first ``inlet_clearance`` planes at the inlet.
    """
    nx = model_scene.shape[0]
    occ = model_scene.occupancy
    rotated = f" (after rotating for the wind, {model_scene.rotation_deg:g} deg)" if model_scene.rotation_deg else ""
    if nx < buffer_cells + min_free_cells:
        raise CfdError(
            f"grid of {nx} cells along the wind{rotated} is too small for an outlet buffer of {buffer_cells} cells "
            f"plus {min_free_cells} free cells; enlarge the domain or reduce buffer_cells")
    if buffer_cells > 0 and occ[nx - buffer_cells:].any():
        first = nx - buffer_cells + int(np.argmax(occ[nx - buffer_cells:].any(axis=(1, 2))))
        raise CfdError(
            f"buildings reach into the outlet buffer zone{rotated}: cells at x index {first} >= {nx - buffer_cells}; "
            f"pad the domain downstream by at least {nx - first} cells or reduce buffer_cells")
    if inlet_clearance > 0 and occ[:inlet_clearance].any():
        frac = float(occ[0].mean())
        raise CfdError(
            f"buildings block the inlet plane{rotated}: solid cells within {inlet_clearance} cell(s) of x = 0 "
            f"({frac:.1%} of the x = 0 plane); pad the domain upstream")


def world_result(
    model_scene: Scene, world_scene: Scene, mean_velocity: np.ndarray, tke: np.ndarray, units: LatticeUnits,
) -> np.ndarray:
    """Model-frame lattice averages -> world-frame SI fields ``(4, nx, ny, nz)`` float32, solids 0.

    ``mean_velocity`` is ``(3, nx, ny, nz)`` and ``tke`` ``(nx, ny, nz)``, both in lattice units
    on the model grid.
    """
    fields = np.empty((4, *model_scene.shape), dtype=np.float32)
    fields[:3] = units.velocity_to_physical(mean_velocity)
    fields[3] = units.tke_to_physical(tke)
    fields[:, model_scene.occupancy] = 0.0
    world = fields_to_world(fields, model_scene)
    # Interpolating rotated fields blends solid zeros into fluid cells and back: re-mask on the world grid.
    world[:, world_scene.occupancy] = 0.0
    world[3] = np.maximum(world[3], 0.0)
    return world


def world_stderr(model_scene: Scene, world_scene: Scene, stderr: np.ndarray, units: LatticeUnits) -> np.ndarray:
    """Model-frame lattice standard errors ``(4, ...)`` (u, v, w, k) -> world-frame SI ``(4, nx, ny, nz)`` float32."""
    var = np.empty((4, *model_scene.shape), dtype=np.float64)
    var[:3] = units.velocity_to_physical(stderr[:3]) ** 2
    var[3] = units.tke_to_physical(stderr[3]) ** 2
    var[:, model_scene.occupancy] = 0.0
    world = variances_to_world(var.astype(np.float32), model_scene)
    world[:, world_scene.occupancy] = 0.0
    return np.sqrt(np.maximum(world, 0.0)).astype(np.float32)


def unstable_fields(scene: Scene) -> np.ndarray:
    """All-NaN ``(4, nx, ny, nz)`` float32 fields for a rejected run."""
    return np.full((4, *scene.shape), np.nan, dtype=np.float32)


def still_air_result(scene: Scene, inflow: Inflow, schedule: Schedule, engine: str, units: LatticeUnits) -> FlowResult:
    """Exact still-air solution (zero flow) without time stepping."""
    diag = Diagnostics(engine=engine, stable=True, reason="stable", units=units.summary(),
                       extra={"still_air": "incident speed 0 m/s: exact zero fields, no time steps"})
    zeros = np.zeros((4, *scene.shape), dtype=np.float32)
    averaging = Averaging("exact", 0, 0, math.inf, 0, 0, dict.fromkeys(FIELD_CHANNELS, 0.0),
                          None if schedule.converge is None else True, "still air: the exact solution")
    return FlowResult(zeros, scene, inflow, schedule, diag, stderr=zeros.copy(), averaging=averaging)


@dataclass(frozen=True)
class StabilityCheck:
    """Flow statistics over the fluid cells at one check, in lattice units, and the verdict."""

    step: int
    stable: bool
    reason: str
    density_min: float
    density_max: float
    density_mean: float
    peak_velocity: float


def check_stability(step: int, rho: np.ndarray, velocity: np.ndarray, inflow: Inflow, max_lattice_velocity: float,
                    density_bounds: tuple[float, float], max_density_drift: float) -> StabilityCheck:
    """The engines' instability test on the fluid cells: NaN/Inf, peak lattice speed, density range and drift.

    ``rho`` is ``(n,)`` and ``velocity`` ``(n, 3)`` over the fluid cells (lattice units).
    """
    with np.errstate(all="ignore"):
        speed2 = np.einsum("...i,...i->...", velocity, velocity)
        if not (np.isfinite(rho).all() and np.isfinite(speed2).all()):
            return StabilityCheck(step, False, f"NaN/Inf in the flow at step {step}", math.nan, math.nan, math.nan,
                                  math.nan)
        peak = float(np.sqrt(speed2.max())) if speed2.size else 0.0
        lo, hi, mean = float(rho.min()), float(rho.max()), float(rho.mean())
    reason = "stable"
    if peak > max_lattice_velocity:
        reason = (f"peak lattice velocity {peak:.3f} exceeds {max_lattice_velocity} at step {step} "
                  f"(inlet top {inflow.lattice_speed_top})")
    elif lo < density_bounds[0] or hi > density_bounds[1]:
        reason = f"density range [{lo:.4f}, {hi:.4f}] left {list(density_bounds)} at step {step}"
    elif abs(mean - 1.0) > max_density_drift:
        reason = f"mean density drifted to {mean:.4f} (limit 1 +- {max_density_drift}) at step {step}"
    return StabilityCheck(step, reason == "stable", reason, lo, hi, mean, peak)


class Simulation(Protocol):
    """What an engine's prepared simulation offers :func:`run_schedule` (model frame, lattice units)."""

    step: int
    samples: int
    shape: tuple[int, int, int]
    fluid: np.ndarray
    units: LatticeUnits

    def run(self, steps: int, sample: bool = False) -> None:
        """Advance ``steps`` (>= 1) steps; with ``sample``, add the flow after the last one to the averages."""
        ...

    def accumulate(self) -> None:
        """Add the current flow to the averages (for a state reached without ``sample``)."""
        ...

    def check(self) -> StabilityCheck: ...

    def averages(self) -> tuple[np.ndarray, np.ndarray]: ...

    def pop_sums(self) -> tuple[np.ndarray, np.ndarray, int]:
        """The running sums of u ``(3, nx, ny, nz)`` and u.u ``(nx, ny, nz)`` (fp64 copies) and their
        sample count since the last call; the sums restart from zero."""
        ...

    def diagnostics_extra(self) -> dict[str, Any]:
        """Engine-specific set-up facts for :attr:`Diagnostics.extra` (plain data)."""
        ...


class EngineSolver(Protocol):
    """What :func:`solve_with` needs of an engine's solver."""

    name: str

    def model_scene(self, scene: Scene, inflow: Inflow) -> Scene: ...

    def prepare_model(self, model: Scene, inflow: Inflow, seed: int) -> Simulation: ...

    def summary(self) -> dict[str, Any]: ...


def solve_with(solver: EngineSolver, scene: Scene, inflow: Inflow, schedule: Schedule, seed: int = 0,
               first_run_compiles: bool = False, progress: Progress | None = None) -> FlowResult:
    """The engines' ``solve``: check the inputs, answer still air exactly, else prepare and :func:`run_schedule`.

    The model scene is validated (and the bad geometry refused) even for still air.
    """
    if not isinstance(schedule, Schedule):
        raise CfdError(f"schedule must be a windplan.cfd.Schedule, got {type(schedule).__name__}")
    t_setup = time.perf_counter()
    model = solver.model_scene(scene, inflow)
    if inflow.still:
        # The exact solution of still air is no flow; stepping it would only add round-off.
        return still_air_result(scene, inflow, schedule, solver.name, inflow.lattice_units(scene.dx, scene.extent[2]))
    sim = solver.prepare_model(model, inflow, seed)
    diag = Diagnostics(engine=solver.name, units=sim.units.summary())
    diag.extra = {"options": solver.summary(), **sim.diagnostics_extra()}
    return run_schedule(sim, model, scene, inflow, schedule, diag, t_setup, first_run_compiles=first_run_compiles,
                        progress=progress)


def run_schedule(sim: Simulation, model_scene: Scene, scene: Scene, inflow: Inflow, schedule: Schedule,
                 diag: Diagnostics, t_setup: float, first_run_compiles: bool = False,
                 progress: Progress | None = None) -> FlowResult:
    """Step ``sim`` through ``schedule`` (averaging in batches, stability checks) into a :class:`FlowResult`.

    Shared by the engines; ``sim.check()`` returns a :class:`StabilityCheck`. A fixed schedule
    averages its window; one with ``converge`` samples from its shortest start-up on, detects
    the end of the start-up, and stops once the sampling errors meet the targets or at the cap
    (:mod:`windplan.cfd.convergence`). A physical instability ends the run with ``stable=False``
    and the reason; an exception inside the engine raises :class:`EngineFailure` naming the
    step. ``t_setup`` is when set-up began (``time.perf_counter()``); with
    ``first_run_compiles`` the first call of ``sim.run`` (a JIT compilation) also counts as
    set-up. ``progress(step, total_steps)`` is called after every stretch of steps.
    """
    conv = schedule.converge
    samples = {int(s) for s in schedule.sample_steps}
    events = sorted(samples | set(range(schedule.check_every, schedule.total_steps + 1, schedule.check_every))
                    | {schedule.total_steps})
    batches = BatchMeans(sim.fluid, batches=conv.batches if conv is not None else FIXED_SCHEDULE_BATCHES)
    per_batch = max(1, conv.batch_steps // schedule.average_every) if conv is not None else 1
    watcher = _ConvergenceWatch(conv, batches) if conv is not None else None
    in_batch, batch_start = 0, schedule.average_start - schedule.average_every
    lo, hi, peak = math.inf, -math.inf, 0.0
    t0 = time.perf_counter()
    first_run_s = 0.0
    try:
        for n, event in enumerate(events):
            # A sampled step tells the engine beforehand, so it can fuse the sampling into the step.
            sim.run(event - sim.step, sample=event in samples)
            if n == 0:
                first_run_s = time.perf_counter() - t0
            if event in samples:
                in_batch += 1
                if in_batch >= per_batch:
                    merged_before = len(batches)
                    batches.add(*sim.pop_sums(), start=batch_start, end=event)
                    if len(batches) < merged_before:  # pairs merged: later batches are twice as long
                        per_batch *= 2
                    in_batch, batch_start = 0, event
                    if watcher is not None and watcher.done(event):
                        break
            if event % schedule.check_every == 0 or event == schedule.total_steps:
                res = sim.check()
                diag.density_history.append((res.step, res.density_mean))
                if res.stable or not math.isnan(res.peak_velocity):
                    lo, hi = min(lo, res.density_min), max(hi, res.density_max)
                    peak = max(peak, res.peak_velocity)
                if not res.stable:
                    diag.stable, diag.reason = False, res.reason
                    break
            if progress is not None:
                progress(sim.step, schedule.total_steps)
        if diag.stable and in_batch:
            batches.add(*sim.pop_sums(), start=batch_start, end=sim.step)
    except (KeyboardInterrupt, EngineFailure):
        raise
    except Exception as exc:  # a bug or out of memory: says nothing about the flow, so never a rejection
        raise EngineFailure(f"the {diag.engine} engine failed at step {sim.step} of {schedule.total_steps}: "
                            f"{type(exc).__name__}: {exc}") from exc
    wall = time.perf_counter() - t0
    diag.setup_time_s = (t0 - t_setup) + (first_run_s if first_run_compiles else 0.0)
    if first_run_compiles:
        diag.extra["jit_first_call_s"] = first_run_s
    diag.steps, diag.wall_time_s, diag.samples = sim.step, wall, sim.samples
    diag.mlups = float(np.prod(sim.shape)) * sim.step / wall / 1e6 if wall > 0 else 0.0
    diag.density_min = lo if math.isfinite(lo) else math.nan
    diag.density_max = hi if math.isfinite(hi) else math.nan
    diag.peak_lattice_velocity = peak
    if not diag.stable:
        return FlowResult(unstable_fields(scene), scene, inflow, schedule, diag)
    if watcher is not None:
        watcher.finish()
    stats = batches.statistics()
    if not (np.isfinite(stats.mean[:, sim.fluid]).all() and np.isfinite(stats.tke[sim.fluid]).all()):
        diag.stable, diag.reason = False, "non-finite time averages"
        return FlowResult(unstable_fields(scene), scene, inflow, schedule, diag)
    per_flow_through = flow_through_steps(model_scene.extent[0], inflow.speed, sim.units)
    averaging = _averaging_record(stats, batches, schedule, watcher, per_flow_through)
    diag.extra["averaging"] = averaging.as_dict()
    return FlowResult(world_result(model_scene, scene, stats.mean, stats.tke, sim.units), scene, inflow, schedule,
                      diag, stderr=world_stderr(model_scene, scene, stats.stderr, sim.units), averaging=averaging)


class _ConvergenceWatch:
    """The ``converge`` schedule's decisions at each closed batch: start-up detected, targets met."""

    def __init__(self, conv: Convergence, batches: BatchMeans) -> None:
        self.conv, self.batches = conv, batches
        self.steady = False
        self.converged = False
        self.errors: dict[str, float] = {}
        self._checked_at = 0

    def done(self, step: int) -> bool:
        b, conv = self.batches, self.conv
        if not self.steady:
            drop = b.startup_batches()
            if drop is None:
                return False
            b.drop_first(drop)
            self.steady = True
        averaged = step - b.first_step
        # Checking costs a pass over every batch: do it when the averaging has grown by a tenth.
        if len(b) < conv.batches or averaged < conv.min_average_steps or averaged < 1.1 * self._checked_at:
            return False
        self._checked_at = averaged
        self.errors = b.statistics().relative_error
        self.converged = all(self.errors[c] <= t for c, t in conv.targets.items())
        return self.converged

    def finish(self) -> None:
        """At the cap: the start-up MSER would cut if the run never became steady, so the estimate is the best kept."""
        if not self.steady and len(self.batches) > 1:
            drop = min(max(mser_truncation(x) for x in self.batches.observables()), len(self.batches) - 2)
            self.batches.drop_first(max(drop, 0))


def _averaging_record(stats: BatchStatistics, batches: BatchMeans, schedule: Schedule,
                      watcher: _ConvergenceWatch | None, per_flow_through: float) -> Averaging:
    errors = stats.relative_error
    start = batches.first_step
    common = {"startup_steps": start, "averaging_steps": batches.ends[-1] - start,
                  "steps_per_flow_through": per_flow_through, "samples": stats.samples, "batches": stats.batches,
                  "relative_error": errors}
    if watcher is None:
        return Averaging("fixed", converged=None, reason="the schedule's fixed window", **common)
    targets = schedule.converge.targets
    missed = {c: t for c, t in targets.items() if errors[c] > t}
    if not missed:
        return Averaging("converge", converged=True, reason="sampling errors met their targets", **common)
    why = ", ".join(f"{c} {errors[c]:.1%} > {t:.1%}" for c, t in missed.items())
    steady = "" if watcher.steady else "; the flow was never detected statistically steady"
    return Averaging("converge", converged=False,
                     reason=f"unconverged at the cap of {schedule.total_steps} steps "
                            f"({schedule.total_steps / per_flow_through:.1f} flow-throughs): {why}{steady}", **common)
