"""The XLB engine of :mod:`windplan.cfd`: XLB 0.3.1 operators on its JAX backend, D3Q19 Smagorinsky-BGK.

XLB (the paper's solver) ships the pieces of a lattice-Boltzmann step as operators (streaming,
equilibrium, collision, boundary conditions). This engine composes them into its own jitted
time step so that it can add what XLB 0.3.1 lacks for an atmospheric boundary layer: a
free-slip top, a sponge before the outlet and boundary masks that are correct on the edges
where two boundaries meet. Everything runs on XLB's JAX backend, so the same code runs on the
CPU, on one GPU, or (through XLB's sharded grid, split along x) on several GPUs.

Lattice and boundaries (model frame, wind along +x)
    XLB stores populations ``(q, nx, ny, nz)`` on the cell centres of the scene grid; a
    boundary condition acts *on* a node. Halfway bounce-back on the outermost nodes puts the
    wall on the cell face, i.e. exactly where the lbmpy engine (ghost-layer walls) and the
    occupancy grid put it. One step (pull scheme, fp32): XLB streaming (periodic rolls), then
    the boundary conditions in this order, each with its own node set and missing-population
    mask built here (XLB's ``IndicesBoundaryMasker`` guesses the normal from all missing
    populations, which is wrong on edge nodes):

    - floor ``z = 0`` and buildings: XLB ``HalfwayBounceBackBC`` (no slip on the cell faces);
    - top ``z = nz``: free slip, **implemented here** (XLB 0.3.1 has none): halfway specular
      reflection, a population leaving the top node at ``(x - c_x, y - c_y)`` upwards comes
      back at ``(x, y)`` with its vertical velocity reversed (mass and tangential momentum
      conserved);
    - inlet ``x = 0`` (nodes of the first plane): XLB ``RegularizedBC("velocity", profile=...)``
      with the Richards & Hoxey log law at the node heights (full velocity vector, JAX path);
    - outlet ``x = nx - 1``: XLB ``RegularizedBC("pressure", rho = 1)`` (default; it also sets
      the tangential velocity on the outlet nodes to 0) or XLB ``ExtrapolationOutflowBC``,
      behind a **sponge**: over the last ``buffer_cells`` planes the molecular relaxation time
      rises quadratically to ``sponge_tau``, as in the lbmpy engine;
    - sides ``y = 0, ny``: periodic (XLB's streaming wraps).

    The inlet and outlet own their whole planes, edges included; the floor and the top fill
    their missing populations there first. Building cells are reset to rest equilibrium after
    every step so they stay finite; their values never reach fluid nodes.

Collision
    XLB ``SmagorinskyLESBGK`` (default) with a per-cell molecular relaxation rate (the
    sponge). XLB writes the eddy relaxation time as ``tau = (tau0 + sqrt(tau0^2 + 36 Cx^2
    |Pi_neq|)) / 2``; lbmpy (Hou et al. 1996) uses ``18 sqrt(2) C^2``. ``smagorinsky`` is the
    lbmpy / Hou constant and is converted, ``Cx = C / 2**0.25``, so both engines run the same
    LES. ``collision="kbc"`` uses XLB's KBC on D3Q27 (KBC needs D3Q27); ``"bgk"`` is plain BGK.

Averages and checks
    Every sampled step the velocity of the post-collision populations is copied to the host
    and added, in place, to float64 running sums of u and of u.u = u^2 + v^2 + w^2
    (k = 1/2 (<u'^2> + <v'^2> + <w'^2>) = 1/2 (<u.u> - <u>.<u>)).
    Boundary nodes whose values a boundary condition imposes or stores auxiliary data in
    (inlet and outlet planes) are not physical: they are left out of the checks, and the
    output fields there copy the neighbouring interior plane. Building cells are 0 (see
    :mod:`windplan.cfd.solver`). Every ``check_every`` steps the flow is checked for NaN/Inf,
    peak lattice speed, density range and mean-density drift; an unstable run stops and
    returns its reason instead of raising.

Only the JAX backend is used: XLB's Warp backend would need the free slip and the sponge
rewritten as Warp kernels (and Warp's kernel cache can reuse a stale kernel when only a
boundary choice changes). The jitted step is memoised per configuration,
grid shape and inlet profile; geometry enters as arrays, so a new scene of the same size
reuses the compilation. xlb, jax and warp are imported only inside this module's functions.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from windplan.cfd.errors import XLB_INSTALL_HINT, CfdError, EngineUnavailableError
from windplan.cfd.inflow import Inflow
from windplan.cfd.options import EngineOptions
from windplan.cfd.schedule import Schedule
from windplan.cfd.solver import (
    FlowResult,
    Progress,
    StabilityCheck,
    check_model_domain,
    check_stability,
    model_scene_for,
    solve_with,
)
from windplan.cfd.units import LatticeUnits
from windplan.conventions import cell_centres
from windplan.geometry.scene import Scene

COLLISIONS: tuple[str, ...] = ("smagorinsky", "kbc", "bgk")
LATTICES: tuple[str, ...] = ("D3Q19", "D3Q27")
OUTLETS: tuple[str, ...] = ("pressure", "extrapolation")
BACKENDS: tuple[str, ...] = ("jax",)

#: lbmpy's Smagorinsky constant C -> XLB's coefficient: 36 Cx^2 = 18 sqrt(2) C^2.
SMAGORINSKY_TO_XLB: float = 2.0 ** -0.25

_XLB_LOCK = threading.RLock()
_RUNNERS: dict[tuple[Any, ...], _Runner] = {}


def _import_xlb() -> Any:
    """``xlb`` with its start-up chatter silenced; a clear error when it (or jax/warp) is missing."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import xlb
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise EngineUnavailableError(f"the xlb engine could not import {exc.name or exc}: run `{XLB_INSTALL_HINT}`") \
            from exc
    except Exception as exc:  # pragma: no cover - e.g. warp >= 1.13 breaks `import xlb`
        raise EngineUnavailableError(
            f"`import xlb` failed ({type(exc).__name__}: {exc}); the working set is `{XLB_INSTALL_HINT}`") from exc
    return xlb


# --- the compiled step ------------------------------------------------------------------------
@dataclass
class _Runner:
    """Jitted functions of one (configuration, grid shape, inlet profile) combination."""

    run: Callable[..., Any]          # (f, n, arrays...) -> f after n steps
    macroscopic: Callable[..., Any]  # f -> (rho (nx, ny, nz), u (3, nx, ny, nz))
    equilibrium: Callable[..., Any]  # (rho, u) -> f
    c: np.ndarray                    # (3, q) int lattice velocities
    w: np.ndarray                    # (q,) weights
    q: int
    sharding: Any                    # XLB grid sharding of (q, nx, ny, nz) fields
    devices: int
    ids: dict[str, int]              # XLB registry ids of the wall, inlet and outlet BCs
    build_time_s: float


def _specular_top(f_pre: Any, f_post: Any, c: np.ndarray, top_fluid: Any) -> Any:
    """Free slip at the top face: halfway specular reflection on the top node plane ``z = nz - 1``.

    ``f_pre`` are the populations before streaming (post-collision of the last step), ``f_post``
    after streaming, both ``(q, nx, ny, nz)``; ``top_fluid`` is a bool ``(nx, ny)`` of the top
    nodes that are fluid. A population arriving at ``(x, y)`` downwards with velocity
    ``(cx, cy, -1)`` is the one that left ``(x - cx, y - cy)`` upwards with ``(cx, cy, +1)``.
    """
    import jax.numpy as jnp

    q = c.shape[1]
    for l in range(q):
        cx, cy, cz = (int(v) for v in c[:, l])
        if cz != -1:
            continue
        m = next(i for i in range(q) if c[0, i] == cx and c[1, i] == cy and c[2, i] == 1)
        source = jnp.roll(f_pre[m, :, :, -1], (cx, cy), axis=(0, 1))
        f_post = f_post.at[l, :, :, -1].set(jnp.where(top_fluid, source, f_post[l, :, :, -1]))
    return f_post


def _build_runner(solver: XlbSolver, shape: tuple[int, int, int], profile: np.ndarray) -> _Runner:
    """Build XLB's operators and jit one time step (and a loop of them) for ``shape``.

    ``profile`` is the inlet velocity [cells/step] at the node heights, shape ``(nz,)``.
    """
    t0 = time.perf_counter()
    xlb = _import_xlb()
    import jax
    import jax.numpy as jnp
    from jax import lax
    from xlb.compute_backend import ComputeBackend
    from xlb.grid import grid_factory
    from xlb.operator.boundary_condition import ExtrapolationOutflowBC, HalfwayBounceBackBC, RegularizedBC
    from xlb.operator.collision import BGK, KBC, SmagorinskyLESBGK
    from xlb.operator.equilibrium import QuadraticEquilibrium
    from xlb.operator.macroscopic import Macroscopic
    from xlb.operator.stream import Stream
    from xlb.precision_policy import PrecisionPolicy

    nx, ny, nz = shape
    backend, precision = ComputeBackend.JAX, PrecisionPolicy.FP32FP32
    lattice = solver.lattice_name
    vs_class = {"D3Q19": xlb.velocity_set.D3Q19, "D3Q27": xlb.velocity_set.D3Q27}[lattice]
    with contextlib.redirect_stdout(io.StringIO()):  # XLB prints every registration and the device found
        velocity_set = vs_class(precision_policy=precision, compute_backend=backend)
        # Some XLB operators build helpers from the global default configuration: set it first.
        xlb.init(velocity_set=velocity_set, default_backend=backend, default_precision_policy=precision)
        kw = {"velocity_set": velocity_set, "precision_policy": precision, "compute_backend": backend}
        grid = grid_factory(shape, compute_backend=backend)
        stream = Stream(**kw)
        macroscopic = Macroscopic(**kw)
        equilibrium = QuadraticEquilibrium(**kw)
        if solver.collision == "smagorinsky":
            collision = SmagorinskyLESBGK(**kw, smagorinsky_coef=solver.smagorinsky * SMAGORINSKY_TO_XLB)
        elif solver.collision == "kbc":
            collision = KBC(**kw)
        else:
            collision = BGK(**kw)
        wall = HalfwayBounceBackBC(**kw)
        prof = np.asarray(profile, dtype=np.float32)
        inlet_values = np.zeros((3, 1, 1, nz), dtype=np.float32)
        inlet_values[0, 0, 0, :] = prof
        inlet = RegularizedBC("velocity", profile=lambda: jnp.asarray(inlet_values), **kw)
        inlet.aux_data_init(None, None, None, None)  # JAX path: evaluates the profile once
        if solver.outlet == "pressure":
            outlet = RegularizedBC("pressure", prescribed_value=1.0, **kw)
            outlet.aux_data_init(None, None, None, None)
        else:
            plane = np.stack(np.meshgrid([nx - 1], np.arange(ny), np.arange(nz), indexing="ij")).reshape(3, -1)
            outlet = ExtrapolationOutflowBC(**kw, indices=[list(map(int, row)) for row in plane])
    c = np.asarray(velocity_set._c, dtype=np.int64)
    w = np.asarray(velocity_set._w, dtype=np.float64)
    q = int(velocity_set.q)
    rest = jnp.asarray(w, dtype=jnp.float32)[:, None, None, None]
    # The bc_mask arrays carry each BC's registry id (int32: XLB's ids keep counting up per process).
    ids = {"wall": int(wall.id), "inlet": int(inlet.id), "outlet": int(outlet.id)}

    def apply(bc: Any, f_pre: Any, f_post: Any, mask: Any, missing: Any) -> Any:
        return bc(f_pre, f_post, mask, missing)

    def step(f: Any, a: dict[str, Any]) -> Any:
        f_stream = stream(f)
        # Walls (floor + buildings): one bounce-back over the whole field with the union mask.
        f_stream = apply(wall, f, f_stream, a["wall_mask"], a["wall_missing"])
        f_stream = _specular_top(f, f_stream, c, a["top_fluid"])
        # Inlet / outlet on their planes only: XLB's JAX BCs evaluate on every node they are given.
        sl_in, sl_out = (slice(None), slice(0, 1)), (slice(None), slice(nx - 1, nx))
        f_in = apply(inlet, f[sl_in], f_stream[sl_in], a["inlet_mask"], a["inlet_missing"])
        f_stream = f_stream.at[sl_in].set(f_in)
        sl_o2 = (slice(None), slice(nx - 2, nx))  # extrapolation needs the neighbour plane
        f_o = apply(outlet, f[sl_o2], f_stream[sl_o2], a["outlet_mask"], a["outlet_missing"])
        f_stream = f_stream.at[sl_out].set(f_o[:, 1:])
        rho, u = macroscopic(f_stream)
        feq = equilibrium(rho, u)
        f_coll = collision(f_stream, feq, rho, u, a["omega"])
        if solver.outlet == "extrapolation":
            f_o = outlet.update_bc_auxilary_data(f_stream[sl_o2], f_coll[sl_o2], a["outlet_mask"],
                                                 a["outlet_missing"])
            f_coll = f_coll.at[sl_out].set(f_o[:, 1:])
        # Building interiors: rest equilibrium, so they stay finite (they never feed fluid nodes).
        return jnp.where(a["solid"][None], rest, f_coll)

    @jax.jit
    def run(f: Any, n: Any, arrays: dict[str, Any]) -> Any:
        return lax.fori_loop(0, n, lambda _, g: step(g, arrays), f)

    @jax.jit
    def moments(f: Any) -> tuple[Any, Any]:
        rho, u = macroscopic(f)
        return rho[0], u

    @jax.jit
    def eq(rho: Any, u: Any) -> Any:
        return equilibrium(rho, u)

    return _Runner(run=run, macroscopic=moments, equilibrium=eq, c=c, w=w, q=q, sharding=grid.sharding,
                   devices=int(grid.nDevices), ids=ids, build_time_s=time.perf_counter() - t0)


def _runner(solver: XlbSolver, shape: tuple[int, int, int], profile: np.ndarray) -> _Runner:
    """The memoised :class:`_Runner` for this configuration, grid shape and inlet profile."""
    key = (solver.collision, solver.lattice_name, solver.outlet, round(solver.smagorinsky, 12), shape,
           np.asarray(profile, dtype=np.float32).tobytes())
    with _XLB_LOCK:
        if key not in _RUNNERS:
            _RUNNERS[key] = _build_runner(solver, shape, profile)
        return _RUNNERS[key]


# --- the simulation -----------------------------------------------------------------------------
class XlbSimulation:
    """One prepared XLB simulation in the model frame; :meth:`XlbSolver.prepare` builds it.

    :meth:`run` steps, :meth:`accumulate` samples the averages, :meth:`check` tests stability,
    :meth:`averages` returns lattice-unit means. ``f`` holds the post-collision populations,
    a JAX array ``(q, nx, ny, nz)`` float32.
    """

    def __init__(self, model_scene: Scene, inflow: Inflow, units: LatticeUnits, solver: XlbSolver,
                 seed: int) -> None:
        import jax
        import jax.numpy as jnp

        t0 = time.perf_counter()
        self.scene, self.inflow, self.units, self.solver = model_scene, inflow, units, solver
        self.shape = model_scene.shape
        nx, ny, nz = self.shape
        self.step = 0
        self.samples = 0
        self._popped = 0  # samples already handed out by pop_sums
        occ = np.asarray(model_scene.occupancy, dtype=bool)
        self.fluid = ~occ
        # Interior fluid nodes: the inlet and outlet planes carry imposed or auxiliary values.
        self.interior = self.fluid.copy()
        self.interior[0] = False
        self.interior[-1] = False
        z = cell_centres(nz, model_scene.dx)  # node heights [m] above the ground plane
        self.profile = np.asarray(units.velocity_to_lattice(inflow.velocity(z)), dtype=np.float64)
        self.runner = r = _runner(solver, self.shape, self.profile)
        ids = r.ids
        self.buffer_cells = solver.buffer_cells_for(nx)
        arrays = self._boundary_arrays(occ, ids)
        arrays["omega"] = self._relaxation(occ)
        put = (lambda a: jax.device_put(a, r.sharding)) if r.devices > 1 else jnp.asarray
        self.arrays = {k: (put(v) if v.ndim == 4 and v.shape[1] == nx else jnp.asarray(v)) for k, v in arrays.items()}
        self.link_counts = {"wall": int(arrays["wall_missing"].sum()), "inlet": int(arrays["inlet_missing"].sum()),
                            "outlet": int(arrays["outlet_missing"].sum()),
                            "top": int(arrays["top_fluid"].sum()) * int((r.c[2] == -1).sum())}
        self.f = put(self._initial(occ, seed))
        self.sum_u = np.zeros((3, nx, ny, nz), dtype=np.float64)
        self.sum_uu = np.zeros((nx, ny, nz), dtype=np.float64)  # sum of u.u = u^2 + v^2 + w^2
        self._scratch = np.empty((nx, ny, nz), dtype=np.float64)
        self.setup_time_s = time.perf_counter() - t0

    # --- set-up ------------------------------------------------------------------------------
    def _boundary_arrays(self, occ: np.ndarray, ids: dict[str, int]) -> dict[str, np.ndarray]:
        """Node sets (int32 ``(1, ...)`` carrying the BC id) and missing-population masks (bool ``(q, ...)``)."""
        nx, ny, nz = self.shape
        c = self.runner.c
        q = c.shape[1]
        # Solid/outside flags around the grid: floor below (wall), nothing beyond inlet/outlet/top
        # (their own BCs), y periodic.
        pad = np.zeros((nx + 2, ny, nz + 2), dtype=bool)
        pad[1:-1, :, 1:-1] = occ
        pad[:, :, 0] = True
        missing = np.zeros((q, nx, ny, nz), dtype=bool)
        for l in range(q):
            cx, cy, cz = (int(v) for v in c[:, l])
            src = pad[1 - cx:1 - cx + nx, :, 1 - cz:1 - cz + nz]  # flag at x - c (pull source)
            missing[l] = np.roll(src, cy, axis=1) & self.fluid
        wall_nodes = missing.any(axis=0)
        inlet_missing = np.zeros((q, 1, ny, nz), dtype=bool)
        inlet_missing[c[0] == 1] = True
        outlet_missing = np.zeros((q, 2, ny, nz), dtype=bool)
        outlet_missing[c[0] == -1, 1] = True
        outlet_mask = np.zeros((1, 2, ny, nz), dtype=np.int32)
        outlet_mask[0, 1] = ids["outlet"]
        return {
            "wall_mask": np.where(wall_nodes, ids["wall"], 0).astype(np.int32)[None],
            "wall_missing": missing,
            "top_fluid": self.fluid[:, :, -1].copy(),
            "inlet_mask": np.full((1, 1, ny, nz), ids["inlet"], dtype=np.int32),
            "inlet_missing": inlet_missing,
            "outlet_mask": outlet_mask,
            "outlet_missing": outlet_missing,
            "solid": occ.copy(),
        }

    def _relaxation(self, occ: np.ndarray) -> np.ndarray:
        """Molecular relaxation rate per node ``(nx, ny, nz)`` float32: physical, sponge ramp, 1 in solids."""
        nx = self.shape[0]
        tau0 = self.units.tau
        tau = np.full(nx, tau0)
        n = self.buffer_cells
        if n > 0:
            s = (np.arange(nx - n, nx) - (nx - n) + 1) / n
            tau[nx - n:] = tau0 + (max(self.solver.sponge_tau, tau0) - tau0) * s**2
        omega = np.broadcast_to((1.0 / tau)[:, None, None], self.shape).astype(np.float32)
        omega[occ] = 1.0
        return omega

    def _initial(self, occ: np.ndarray, seed: int) -> Any:
        import jax.numpy as jnp

        nx, ny, nz = self.shape
        u = np.zeros((3, nx, ny, nz))
        u[0] = self.profile[None, None, :]
        rng = np.random.default_rng(seed)
        u += self.solver.initial_noise * self.inflow.lattice_speed_top * rng.standard_normal((3, nx, ny, nz))
        u[:, occ] = 0.0
        rho = jnp.ones((1, nx, ny, nz), dtype=jnp.float32)
        return np.asarray(self.runner.equilibrium(rho, jnp.asarray(u, dtype=jnp.float32)))

    # --- stepping ------------------------------------------------------------------------------
    def run(self, steps: int, sample: bool = False) -> None:
        """Advance ``steps`` time steps (one jitted loop); with ``sample``, then :meth:`accumulate`."""
        steps = int(steps)
        if steps <= 0:
            return
        self.f = self.runner.run(self.f, steps, self.arrays)
        self.f.block_until_ready()
        self.step += steps
        if sample:
            self.accumulate()

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Current density ``(nx, ny, nz)`` and velocity ``(3, nx, ny, nz)`` [lattice units], host float32."""
        rho, u = self.runner.macroscopic(self.f)
        return np.asarray(rho), np.asarray(u)

    def accumulate(self) -> None:
        """Add the current velocity to the float64 running sums of u and u^2."""
        _, u = self.runner.macroscopic(self.f)
        u = np.asarray(u)
        x = self._scratch  # one fp64 component at a time, no temporaries: squares of fp32 values are exact
        for i in range(3):
            np.copyto(x, u[i])
            self.sum_u[i] += x
            np.multiply(x, x, out=x)
            self.sum_uu += x
        self.samples += 1

    def check(self) -> StabilityCheck:
        """Stability statistics over interior fluid nodes now, with the solver's thresholds applied."""
        rho, vel = self.moments()
        s = self.solver
        # Velocity is channel-first here: move the components last for the shared check.
        return check_stability(self.step, rho[self.interior], np.moveaxis(vel, 0, -1)[self.interior], self.inflow,
                               s.max_lattice_velocity, s.density_bounds, s.max_density_drift)

    def diagnostics_extra(self) -> dict[str, Any]:
        """Lattice, device and boundary facts for :attr:`Diagnostics.extra`."""
        return {"lattice": self.solver.lattice_name, "devices": self.runner.devices, "buffer_cells": self.buffer_cells,
                "links": self.link_counts, "operator_build_s": self.runner.build_time_s}

    def pop_sums(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Sums of u ``(3, nx, ny, nz)`` and u.u (fp64) and their samples since the last call; resets them.

        The inlet and outlet planes copy their interior neighbours, as in :meth:`averages`.
        """
        count = self.samples - self._popped
        sum_u, sum_uu = self.sum_u.copy(), self.sum_uu.copy()
        for plane, neighbour in ((0, 1), (-1, -2)):
            sum_u[:, plane] = sum_u[:, neighbour]
            sum_uu[plane] = sum_uu[neighbour]
        self.sum_u[...] = 0.0
        self.sum_uu[...] = 0.0
        self._popped = self.samples
        return sum_u, sum_uu, count

    def averages(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean velocity ``(3, nx, ny, nz)`` and TKE ``(nx, ny, nz)`` in lattice units (float64) of the samples
        since the last :meth:`pop_sums`.

        The inlet and outlet planes copy their interior neighbours (their own values are imposed
        by, or hold auxiliary data of, the boundary conditions).
        """
        if self.samples == self._popped:
            raise CfdError("no samples have been accumulated")
        n = float(self.samples - self._popped)
        mean = self.sum_u / n
        tke = 0.5 * np.maximum(self.sum_uu / n - (mean * mean).sum(axis=0), 0.0)
        for plane, neighbour in ((0, 1), (-1, -2)):
            mean[:, plane] = mean[:, neighbour]
            tke[plane] = tke[neighbour]
        return mean, tke


# --- the solver ----------------------------------------------------------------------------------
@dataclass
class XlbSolver(EngineOptions):
    """XLB Lattice-Boltzmann engine (JAX backend): D3Q19 Smagorinsky-BGK, fp32, log-law inlet, free-slip top.

    Takes the shared options of :class:`~windplan.cfd.options.EngineOptions`, ``smagorinsky``
    converted for XLB (used by ``collision="smagorinsky"`` only) and ``inlet_clearance`` at
    least 1 (the inlet nodes must be fluid), and these:

    Parameters
    ----------
    collision
        ``"smagorinsky"`` (XLB SmagorinskyLESBGK), ``"kbc"`` (XLB KBC, needs D3Q27) or ``"bgk"``.
    lattice
        ``"D3Q19"`` or ``"D3Q27"``; None picks D3Q27 for KBC and D3Q19 otherwise.
    outlet
        ``"pressure"`` (XLB RegularizedBC at rho = 1, default) or ``"extrapolation"`` (XLB
        ExtrapolationOutflowBC).
    backend
        ``"jax"`` (the only one: XLB's JAX backend runs on CPU, one GPU or several).
    """

    MIN_INLET_CLEARANCE: ClassVar[int] = 1
    INLET_CLEARANCE_WHY: ClassVar[str] = " for XLB (its inlet nodes must be fluid)"

    collision: str = "smagorinsky"
    lattice: str | None = None
    outlet: str = "pressure"
    backend: str = "jax"
    name: str = field(default="xlb", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.collision not in COLLISIONS:
            raise CfdError(f"collision must be one of {COLLISIONS}, got {self.collision!r}")
        if self.lattice is not None and self.lattice not in LATTICES:
            raise CfdError(f"lattice must be None or one of {LATTICES}, got {self.lattice!r}")
        if self.collision == "kbc" and self.lattice_name != "D3Q27":
            raise CfdError("XLB's KBC collision needs the D3Q27 lattice: use lattice='D3Q27' (or None)")
        if self.outlet not in OUTLETS:
            raise CfdError(f"outlet must be one of {OUTLETS}, got {self.outlet!r}")
        if self.backend not in BACKENDS:
            raise CfdError(
                f"backend must be one of {BACKENDS}, got {self.backend!r}: the free-slip top and the sponge of this "
                "engine are JAX code (XLB's Warp backend would need them as Warp kernels)")

    @property
    def lattice_name(self) -> str:
        """The velocity set actually used."""
        if self.lattice is not None:
            return self.lattice
        return "D3Q27" if self.collision == "kbc" else "D3Q19"

    def model_scene(self, scene: Scene, inflow: Inflow) -> Scene:
        """``scene`` rotated into the model frame of ``inflow``, checked against the inlet, sponge and outlet."""
        if inflow.turbulence is not None:
            # XLB 0.3.1's velocity boundary conditions evaluate their profile once (aux_data_init on the JAX
            # path) and take no time argument, so this engine cannot impose a fluctuating inlet.
            raise CfdError("the xlb engine takes no turbulent inlet (XLB 0.3.1's velocity boundary conditions hold "
                           "a fixed profile): use cfd/engine=lbmpy, or the laminar inlet (inflow.turbulence=null)")
        model = model_scene_for(scene, inflow)
        check_model_domain(model, self.buffer_cells_for(model.shape[0]), self.inlet_clearance)
        if model.occupancy[-1].any():
            raise CfdError("buildings touch the outlet plane (the XLB outlet nodes must be fluid); "
                           "pad the domain downstream")
        if min(model.shape) < 3:
            raise CfdError(f"the XLB engine needs at least 3 cells along every axis, got {model.shape}")
        return model

    def prepare(self, scene: Scene, inflow: Inflow, seed: int = 0) -> XlbSimulation:
        """Validate the inputs and set up a simulation in the model frame of ``inflow`` (world-frame ``scene``)."""
        return self.prepare_model(self.model_scene(scene, inflow), inflow, seed)

    def prepare_model(self, model: Scene, inflow: Inflow, seed: int) -> XlbSimulation:
        """Set up a simulation on a model-frame scene that :meth:`model_scene` has validated."""
        return XlbSimulation(model, inflow, inflow.lattice_units(model.dx, model.extent[2]), self, int(seed))

    def solve(self, scene: Scene, inflow: Inflow, schedule: Schedule, seed: int = 0,
              progress: Progress | None = None) -> FlowResult:
        """Simulate ``inflow`` over ``scene`` following ``schedule``; see :class:`windplan.cfd.solver.Solver`."""
        return solve_with(self, scene, inflow, schedule, seed, first_run_compiles=True, progress=progress)

    def summary(self) -> dict[str, Any]:
        """Plain-data options for logs and JSON."""
        return {**self.shared_summary(), "collision": self.collision, "lattice": self.lattice_name,
                "outlet": self.outlet, "backend": self.backend}
