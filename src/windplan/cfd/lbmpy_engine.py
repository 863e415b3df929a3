"""The CPU engine of :mod:`windplan.cfd`: lbmpy / pystencils kernels, D3Q19, SRT + Smagorinsky LES, fp32.

Lattice and boundaries (model frame, wind along +x)
    Populations live in two fp32 arrays of shape ``(nx+2, ny+2, nz+2, 19)`` (one ghost layer,
    ``fzyx`` memory layout so the x loop vectorises), zero-centred (``f - w``) for fp32
    accuracy, incompressible second-order (discrete Hermite) equilibrium. One time step is: periodic copy of the y ghost
    layers (when the sides are periodic), boundary kernels writing into ghost and solid
    cells, then one fused pull-stream + collide kernel. Boundary conditions, all half-way:

    - inlet ``x = 0``: velocity bounce-back (UBB) with the Richards & Hoxey log law, evaluated
      at each link's mid-point height;
    - floor ``z = 0``: no-slip bounce-back (``floor="no_slip"``), or the log law's wall model
      (``floor="log_law"``): free slip plus the wall stress of the log law over roughness z0 for
      the first cell's velocity, taken out as a body force (Schumann 1975) — a bounce-back floor
      at metre-sized cells has a wall stress set by the LES, not by z0, and slows the first
      cells to half the log law;
    - buildings: no-slip bounce-back;
    - top ``z = nz``: free slip (specular reflection);
    - sides ``y = 0, ny``: periodic (default) or free slip;
    - outlet ``x = nx``: fixed density rho = 1 (anti-bounce-back with the local velocity,
      default) or zero-gradient extrapolation, behind a **sponge**: over the last
      ``buffer_cells`` planes the molecular relaxation time rises quadratically from its
      physical value to ``sponge_tau`` (1.0 by default), damping eddies before they reach the
      pressure outlet. Buildings may not reach into the sponge.

The floor, the top and the fixed-density outlet each run as one kernel over their plane (every
fluid cell there has the same five links); buildings, the inlet and the other options use lbmpy's
index-list boundary kernels, and ``boundary_kernels="index"`` runs every boundary that way, the
reference the plane kernels are tested against. At the campaign grids this, and AVX2 lanes
where 8 but not 16 cells divide nx, made a step 1.4-2x faster (``bench/lbm.py``).

Kernels do not depend on the grid size or geometry (field shapes are run-time arguments and
boundaries are index lists), so one compilation serves every scene (:mod:`windplan.cfd.lbmpy_kernels`).
They are cached on disk by pystencils (``$PYSTENCILS_CACHE_DIR/cpujit`` or
``~/.cache/pystencils/cpujit``); the module builder lists fields in a fixed order so the cache
also hits in a new process.

Averages are running fp64 sums of u (three components) and of u.u = u^2 + v^2 + w^2 per cell;
k = 1/2 (<u'^2> + <v'^2> + <w'^2>) = 1/2 (<u.u> - <u>.<u>) needs no more. A sampled step runs
a second build of the stream-collide kernel that also stores the velocity it computes anyway
(fp32, the collision conserves it), then a vectorised kernel adds that velocity to the fp64
sums in one pass, in place: 12 bytes read and 32 read + 32 written per cell, against 76 + 96
when the velocity is recomputed from the populations and u^2 summed per component (the
accumulation is memory-bound; every sampled step costs about a fifth of a step here, see
``bench/lbm.py``). The flow is checked every ``check_every`` steps for
NaN/Inf, peak lattice speed, density range and mean-density drift; an unstable run stops
there and returns its reason (see :mod:`windplan.cfd.solver`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError
from windplan.cfd.inflow import KAPPA, Inflow
from windplan.cfd.lbmpy_kernels import _Kernels, _resolve_threads, load_kernels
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
from windplan.cfd.turbulence import TurbulentInlet
from windplan.cfd.units import LatticeUnits
from windplan.geometry.scene import Scene

SIDES: tuple[str, ...] = ("periodic", "free_slip")
FLOORS: tuple[str, ...] = ("no_slip", "log_law")
OUTLETS: tuple[str, ...] = ("fixed_density", "extrapolation")
VECTORIZE: tuple[str, ...] = ("auto", "avx512", "avx", "none")
BOUNDARY_KERNELS: tuple[str, ...] = ("fused", "index")

# Cell flags of the padded grid.
_FLUID, _WALL, _INLET, _OUTLET, _TOP, _SOUTH, _NORTH = range(7)


# --- arrays ------------------------------------------------------------------------------------
def _padded(shape: tuple[int, int, int], values: int, dtype: type) -> np.ndarray:
    """Zeroed array ``(nx+2, ny+2, nz+2[, values])`` with x fastest in memory (pystencils ``fzyx``)."""
    nx, ny, nz = (n + 2 for n in shape)
    if values == 1:
        return np.zeros((nz, ny, nx), dtype=dtype).transpose(2, 1, 0)
    return np.zeros((values, nz, ny, nx), dtype=dtype).transpose(3, 2, 1, 0)


def _flags(occupancy: np.ndarray, sides: str) -> np.ndarray:
    """Cell flags of the padded grid; later assignments win at edges and corners."""
    nx, ny, nz = occupancy.shape
    flags = np.full((nx + 2, ny + 2, nz + 2), _FLUID, dtype=np.uint8)
    flags[1:-1, 1:-1, 1:-1][occupancy] = _WALL
    flags[0] = _INLET
    flags[-1] = _OUTLET
    if sides == "periodic":
        # Ghost rows mirror their periodic images, so buildings at y = 0 or ny-1 bounce back across the seam.
        flags[:, 0] = flags[:, ny]
        flags[:, -1] = flags[:, 1]
    else:
        flags[1:-1, 0] = _SOUTH
        flags[1:-1, -1] = _NORTH
    flags[:, :, 0] = _WALL
    flags[:, :, -1] = _TOP
    return flags


def _links(flags: np.ndarray, flag: int, stencil: np.ndarray) -> tuple[np.ndarray, ...]:
    """Links (fluid cell, direction) whose neighbour carries ``flag``: padded x, y, z and dir, sorted for locality."""
    nx, ny, nz = (n - 2 for n in flags.shape)
    fluid = flags[1:-1, 1:-1, 1:-1] == _FLUID
    parts: list[tuple[np.ndarray, ...]] = []
    for d, (cx, cy, cz) in enumerate(stencil):
        if cx == cy == cz == 0:
            continue
        neighbour = flags[1 + cx:1 + cx + nx, 1 + cy:1 + cy + ny, 1 + cz:1 + cz + nz] == flag
        i, j, k = np.nonzero(fluid & neighbour)
        parts.append((i + 1, j + 1, k + 1, np.full(i.shape, d)))
    if not parts:
        return tuple(np.zeros(0, dtype=np.int64) for _ in range(4))
    x, y, z, d = (np.concatenate(p) for p in zip(*parts))
    order = np.lexsort((x, y, z, d))
    return x[order], y[order], z[order], d[order]


# --- the simulation ------------------------------------------------------------------------------
class LbmpySimulation:
    """One prepared lattice simulation in the model frame; :meth:`LbmpySolver.prepare` builds it.

    Exposed for benchmarks and diagnostics: :meth:`run` steps (and samples the averages with
    ``sample=True``), :meth:`accumulate` samples the current state, :meth:`check` tests stability, :meth:`averages` returns lattice-unit means.
    """

    def __init__(self, kernels: _Kernels, model_scene: Scene, inflow: Inflow, units: LatticeUnits,
                 solver: LbmpySolver, seed: int) -> None:
        t0 = time.perf_counter()
        self.kernels = kernels
        self.scene = model_scene
        self.inflow = inflow
        self.units = units
        self.solver = solver
        self.shape = model_scene.shape
        self.step = 0
        self.samples = 0
        self._popped = 0  # samples already handed out by pop_sums
        self.fluid = ~model_scene.occupancy
        self._periodic = solver.sides == "periodic"

        self.src = _padded(self.shape, 19, np.float32)
        self.dst = _padded(self.shape, 19, np.float32)
        self.omega = _padded(self.shape, 1, np.float32)
        self.fluid_mask = _padded(self.shape, 1, np.float32)  # 1 in fluid cells: the plane boundary kernels' links
        self.fluid_mask[1:-1, 1:-1, 1:-1] = self.fluid
        if self._periodic:  # the wall-modelled floor reflects from tangential neighbours across the seam too
            self.fluid_mask[:, 0] = self.fluid_mask[:, -2]
            self.fluid_mask[:, -1] = self.fluid_mask[:, 1]
        self._wall_drag = 0.0
        if solver.floor == "log_law":
            # C = (kappa / ln(z1 / z0))^2 at the first cell centre z1 = dx / 2 (lattice units: force per cell).
            z1 = 1.5 * model_scene.dx
            if z1 <= inflow.z0:
                raise CfdError(f"the log-law floor needs the first cell centre ({z1:g} m) above the roughness length "
                               f"z0 = {inflow.z0:g} m: refine z0 or use floor=no_slip")
            self._wall_drag = (KAPPA / np.log(z1 / inflow.z0)) ** 2
        self.rho = _padded(self.shape, 1, np.float32)
        self.vel = _padded(self.shape, 3, np.float32)
        self.sum_u = _padded(self.shape, 3, np.float64)
        self.sum_uu = _padded(self.shape, 1, np.float64)  # sum of u.u = u^2 + v^2 + w^2

        self._set_relaxation()
        self._initialise(seed)
        self._inlet_index: np.ndarray | None = None
        self._set_boundaries()
        self.inlet_turbulence: TurbulentInlet | None = None
        if inflow.turbulence is not None and self._inlet_index is not None:
            _nx, ny, nz = self.shape
            self.inlet_turbulence = TurbulentInlet(inflow, units, model_scene.extent, ny, nz, model_scene.dx,
                                                   self._periodic, seed)

        c = solver.smagorinsky
        self._stream_args = [{"src": self.src, "dst": self.dst, "omega_field": self.omega, "smagorinsky_constant": c},
                             {"src": self.dst, "dst": self.src, "omega_field": self.omega, "smagorinsky_constant": c}]
        self._parity = 0
        self.setup_time_s = time.perf_counter() - t0

    # --- set-up ----------------------------------------------------------------------------
    def _profile_lattice(self, z: np.ndarray) -> np.ndarray:
        """Inlet velocity [cells/step] at heights ``z`` [m]."""
        return np.asarray(self.units.velocity_to_lattice(self.inflow.velocity(z)), dtype=np.float64)

    def _set_relaxation(self) -> None:
        nx = self.shape[0]
        tau0 = self.units.tau
        tau = np.full(nx, tau0)
        n = self.solver.buffer_cells_for(nx)
        if n > 0:
            s = (np.arange(nx - n, nx) - (nx - n) + 1) / n
            tau[nx - n:] = tau0 + (max(self.solver.sponge_tau, tau0) - tau0) * s**2
        self.omega[...] = np.float32(1.0 / tau0)
        self.omega[1:-1, 1:-1, 1:-1] = (1.0 / tau)[:, None, None]
        # Solid cells are stepped too (their values never reach the fluid); tau = 1 keeps them tame.
        self.omega[1:-1, 1:-1, 1:-1][self.scene.occupancy] = 1.0
        self.buffer_cells = n

    def _equilibrium(self, u: np.ndarray) -> np.ndarray:
        """Zero-centred incompressible equilibrium ``f - w`` for velocities ``(..., 3)`` at rho = 1."""
        c = self.kernels.stencil.astype(np.float64)
        w = self.kernels.weights
        cu = u @ c.T
        usq = (u * u).sum(axis=-1, keepdims=True)
        return (w * (3.0 * cu + 4.5 * cu * cu - 1.5 * usq)).astype(np.float32)

    def _initialise(self, seed: int) -> None:
        nx, ny, nz = self.shape
        dx = self.scene.dx
        z = (np.arange(nz + 2) - 0.5) * dx  # padded cell-centre heights; the floor ghost lies below ground
        u = np.zeros((nx + 2, ny + 2, nz + 2, 3))
        u[..., 0] = np.where(z > 0.0, self._profile_lattice(z), 0.0)[None, None, :]
        rng = np.random.default_rng(seed)
        noise = self.solver.initial_noise * self.inflow.lattice_speed_top
        u[1:-1, 1:-1, 1:-1] += noise * rng.standard_normal((nx, ny, nz, 3))
        u[1:-1, 1:-1, 1:-1][self.scene.occupancy] = 0.0
        self.src[...] = self._equilibrium(u)
        self.dst[...] = self.src

    def _set_boundaries(self) -> None:
        flags = _flags(self.scene.occupancy, self.solver.sides)
        stencil = self.kernels.stencil
        flag_of = {"wall": _WALL, "inlet": _INLET, "top": _TOP, "outlet": _OUTLET, "south": _SOUTH, "north": _NORTH}
        fused = self.solver.boundary_kernels == "fused"
        # Plane kernels first: the fixed-density outlet's writes into the floor and top ghost planes
        # are overwritten by the floor and top kernels after it (see _plane_boundaries).
        planes = self.kernels.planes if fused else {}
        floor = "floor_slip" if self.solver.floor == "log_law" else "floor"
        self._plane_calls: list[Callable[..., None]] = [planes[n] for n in ("outlet", floor, "top") if n in planes]
        self._floor_stress = self.kernels.planes["floor_stress"] if self.solver.floor == "log_law" else None
        self._boundary_calls: list[tuple[Callable[..., None], np.ndarray]] = []
        self.link_counts: dict[str, int] = {}
        for name, (kernel, dtype) in self.kernels.boundaries.items():
            x, y, z, d = _links(flags, flag_of[name], stencil)
            self.link_counts[name] = int(x.size)
            if name in planes:
                continue
            if name == "wall" and "floor" in planes:
                keep = ~((z == 1) & (stencil[d, 2] == -1))  # the floor plane kernel has these
                x, y, z, d = x[keep], y[keep], z[keep], d[keep]
            if x.size == 0:
                continue
            index = np.zeros(x.size, dtype=dtype)
            index["x"], index["y"], index["z"], index["dir"] = x, y, z, d
            if name == "inlet":
                # Half-way bounce-back: the wall velocity belongs to the link mid-point, half a cell off the centre.
                z_mid = (z - 1 + 0.5 + 0.5 * stencil[d, 2]) * self.scene.dx
                index["vel_0"] = self._profile_lattice(z_mid)
                # The fluctuations of the synthetic turbulence are those of the link's fluid cell.
                self._inlet_index, self._inlet_yz, self._inlet_mean = index, (y - 1, z - 1), index["vel_0"].copy()
            self._boundary_calls.append((kernel, index))
        ny = self.shape[1]
        # (ghost row, its periodic image, populations) copied before the boundary kernels. The ghost
        # rows feed the five populations entering y = 1 (and y = ny) and the free-slip top and the
        # extrapolation outlet, which read only those five; the "index" reference copies all 19.
        self._periodic_rows: list[tuple[int, int, Any]] = []
        if self._periodic:
            for ghost, image, cy in ((0, ny, 1), (ny + 1, 1, -1)):
                pops: Any = slice(None)
                if fused:
                    pops = [int(i) for i in np.flatnonzero(stencil[:, 1] == cy)]
                self._periodic_rows.append((ghost, image, pops))

    # --- stepping -------------------------------------------------------------------------------
    def run(self, steps: int, sample: bool = False) -> None:
        """Advance ``steps`` time steps; with ``sample``, add the flow after the last one to the averages.

        A sampled last step runs the stream-collide kernel that also stores its velocity, and one
        pass adds it to the fp64 sums: cheaper than :meth:`accumulate` after the step.
        """
        steps = int(steps)
        stream, stream_sample = self.kernels.stream, self.kernels.stream_sample
        planes, calls = self._plane_calls, self._boundary_calls
        rows, mask = self._periodic_rows, self.fluid_mask
        for n in range(steps):
            args = self._stream_args[self._parity]
            src = args["src"]
            if self.inlet_turbulence is not None:
                self._drive_inlet()
            if self._floor_stress is not None:  # before the periodic copy, so the ghost rows carry it too
                self._floor_stress(src=src, fluid=mask, wall_drag=self._wall_drag)
            for ghost, image, pops in rows:
                src[:, ghost, :, pops] = src[:, image, :, pops]
            for plane in planes:
                plane(src=src, fluid=mask)
            for kernel, index in calls:
                kernel(src=src, indexField=index)
            if sample and n == steps - 1:
                stream_sample(vel=self.vel, **args)
            else:
                stream(**args)
            self._parity ^= 1
        self.step += steps
        if sample and steps > 0:
            self._add_velocity()

    def _drive_inlet(self) -> None:
        """Write this step's inlet velocity, mean profile plus synthetic fluctuation, into the inlet links.

        Per generated plane the links' values and their change to the next plane are gathered
        once; per step only ``start + frac * change`` is written (3 strided stores).
        """
        inlet = self.inlet_turbulence
        frac, new = inlet.advance_step()
        if new:
            index, (y, z) = self._inlet_index, self._inlet_yz
            flat = y * self.shape[2] + z
            prev = inlet.previous.reshape(3, -1)[:, flat]
            nxt = inlet.next.reshape(3, -1)[:, flat]
            prev[0] += self._inlet_mean
            nxt[0] += self._inlet_mean
            self._inlet_links = (prev.astype(np.float32), (nxt - prev).astype(np.float32),
                                 [index[name] for name in ("vel_0", "vel_1", "vel_2")], np.empty(flat.size, np.float32))
        start, change, targets, scratch = self._inlet_links
        for i, target in enumerate(targets):
            np.multiply(change[i], np.float32(frac), out=scratch)
            np.add(scratch, start[i], out=target)

    @property
    def pdfs(self) -> np.ndarray:
        """Current post-collision populations (zero-centred), padded ``(nx+2, ny+2, nz+2, 19)``."""
        return self._stream_args[self._parity]["src"]

    def _add_velocity(self) -> None:
        """Add the velocity field ``self.vel`` to the running sums of u and u.u (fp64, in place)."""
        self.kernels.accumulate(vel=self.vel, sum_u=self.sum_u, sum_uu=self.sum_uu)
        self.samples += 1

    def accumulate(self) -> None:
        """Add the current velocity (recomputed from the populations) to the running sums of u and u.u (fp64).

        For a state reached by :meth:`run` without ``sample``; ``run(steps, sample=True)`` samples
        the last step for less.
        """
        self.kernels.moments(src=self.pdfs, rho=self.rho, vel=self.vel)
        self._add_velocity()

    def pop_sums(self) -> tuple[np.ndarray, np.ndarray, int]:
        """Sums of u ``(3, nx, ny, nz)`` and u.u (fp64 copies) and their samples since the last call; resets them."""
        count = self.samples - self._popped
        sum_u = np.moveaxis(self.sum_u[1:-1, 1:-1, 1:-1], -1, 0).copy()
        sum_uu = self.sum_uu[1:-1, 1:-1, 1:-1].copy()
        self.sum_u[...] = 0.0
        self.sum_uu[...] = 0.0
        self._popped = self.samples
        return sum_u, sum_uu, count

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Current density ``(nx, ny, nz)`` and velocity ``(nx, ny, nz, 3)`` [lattice units], views."""
        self.kernels.moments(src=self.pdfs, rho=self.rho, vel=self.vel)
        return self.rho[1:-1, 1:-1, 1:-1], self.vel[1:-1, 1:-1, 1:-1]

    def check(self) -> StabilityCheck:
        """Stability statistics over fluid cells now, with the solver's thresholds applied."""
        rho, vel = self.moments()
        s = self.solver
        return check_stability(self.step, rho[self.fluid], vel[self.fluid], self.inflow, s.max_lattice_velocity,
                               s.density_bounds, s.max_density_drift)

    def diagnostics_extra(self) -> dict[str, Any]:
        """Kernel and boundary facts for :attr:`Diagnostics.extra`."""
        return {"vectorize": self.kernels.vectorize, "threads": self.kernels.threads, "buffer_cells": self.buffer_cells,
                "links": self.link_counts, "kernel_load_s": self.kernels.compile_time_s,
                "inlet_turbulence": None if self.inlet_turbulence is None else self.inlet_turbulence.summary()}

    def averages(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean velocity ``(3, nx, ny, nz)`` and TKE ``(nx, ny, nz)`` in lattice units (float64) of the samples
        since the last :meth:`pop_sums` (all of them when it was never called)."""
        if self.samples == self._popped:
            raise CfdError("no samples have been accumulated")
        n = float(self.samples - self._popped)
        mean = self.sum_u[1:-1, 1:-1, 1:-1] / n
        # k = 1/2 (<u.u> - <u>.<u>); round-off can leave it a hair below 0 in steady cells.
        tke = 0.5 * np.maximum(self.sum_uu[1:-1, 1:-1, 1:-1] / n - (mean * mean).sum(axis=-1), 0.0)
        return np.moveaxis(mean, -1, 0), tke


# --- the solver ----------------------------------------------------------------------------------
@dataclass
class LbmpySolver(EngineOptions):
    """CPU Lattice-Boltzmann engine (lbmpy): D3Q19 SRT + Smagorinsky LES, fp32, vectorised, OpenMP.

    Takes the shared options of :class:`~windplan.cfd.options.EngineOptions` (``smagorinsky``,
    ``buffer_cells``, ``sponge_tau``, ``inlet_clearance``, ``initial_noise``,
    ``max_lattice_velocity``, ``density_bounds``, ``max_density_drift``) and these:

    Parameters
    ----------
    sides
        ``"periodic"`` or ``"free_slip"`` lateral boundaries (y = 0 and y = ny).
    floor
        ``"no_slip"`` (bounce-back) or ``"log_law"`` (the wall model over the inflow's roughness z0;
        needs ``boundary_kernels="fused"``).
    outlet
        ``"fixed_density"`` (rho = 1, default) or ``"extrapolation"``.
    threads
        OpenMP threads compiled into the kernels; None uses ``OMP_NUM_THREADS`` or min(2, cores).
    vectorize
        ``"auto"`` (per grid: AVX-512, or AVX2 where 8 but not 16 divides nx; else scalar),
        ``"avx512"``, ``"avx"`` or ``"none"``.
    boundary_kernels
        ``"fused"`` (default): one kernel per plane for the floor, the top and the fixed-density
        outlet, index lists for the rest; ``"index"``: every boundary by lbmpy's index-list
        kernels, the slower reference the fused one is tested against (same boundary conditions;
        the flow agrees to fp32 round-off).
    cache_dir
        Kernel cache root (``<cache_dir>/cpujit``); None uses ``PYSTENCILS_CACHE_DIR`` or the user cache.
    """

    sides: str = "periodic"
    floor: str = "no_slip"
    outlet: str = "fixed_density"
    threads: int | None = None
    vectorize: str = "auto"
    boundary_kernels: str = "fused"
    cache_dir: str | Path | None = None
    name: str = field(default="lbmpy", init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sides not in SIDES:
            raise CfdError(f"sides must be one of {SIDES}, got {self.sides!r}")
        if self.outlet not in OUTLETS:
            raise CfdError(f"outlet must be one of {OUTLETS}, got {self.outlet!r}")
        if self.floor not in FLOORS:
            raise CfdError(f"floor must be one of {FLOORS}, got {self.floor!r}")
        if self.floor == "log_law" and self.boundary_kernels != "fused":
            raise CfdError('floor="log_law" runs on the plane kernels: it needs boundary_kernels="fused"')
        if self.vectorize not in VECTORIZE:
            raise CfdError(f"vectorize must be one of {VECTORIZE}, got {self.vectorize!r}")
        if self.boundary_kernels not in BOUNDARY_KERNELS:
            raise CfdError(f"boundary_kernels must be one of {BOUNDARY_KERNELS}, got {self.boundary_kernels!r}")
        self.threads = _resolve_threads(self.threads)

    def kernels(self, nx: int | None = None) -> _Kernels:
        """The compiled kernels of this configuration for grids of ``nx`` cells along x (compiled or loaded on first use)."""
        return load_kernels(self.sides, self.outlet, self.threads, self.vectorize, self.cache_dir, nx)

    def model_scene(self, scene: Scene, inflow: Inflow) -> Scene:
        """``scene`` rotated into the model frame of ``inflow``, checked against the inlet and the sponge."""
        model = model_scene_for(scene, inflow)
        check_model_domain(model, self.buffer_cells_for(model.shape[0]), self.inlet_clearance)
        return model

    def prepare(self, scene: Scene, inflow: Inflow, seed: int = 0) -> LbmpySimulation:
        """Validate the inputs and set up a simulation in the model frame of ``inflow`` (world-frame ``scene``)."""
        return self.prepare_model(self.model_scene(scene, inflow), inflow, seed)

    def prepare_model(self, model: Scene, inflow: Inflow, seed: int) -> LbmpySimulation:
        """Set up a simulation on a model-frame scene that :meth:`model_scene` has validated."""
        units = inflow.lattice_units(model.dx, model.extent[2])
        # lbmpy builds boundary index lists through pyximport, whose distutils run resets the
        # root logger to WARNING (silencing the caller's INFO logs): put the level back.
        root_level = logging.getLogger().level
        try:
            return LbmpySimulation(self.kernels(model.shape[0]), model, inflow, units, self, int(seed))
        finally:
            logging.getLogger().setLevel(root_level)

    def solve(self, scene: Scene, inflow: Inflow, schedule: Schedule, seed: int = 0,
              progress: Progress | None = None) -> FlowResult:
        """Simulate ``inflow`` over ``scene`` following ``schedule``; see :class:`windplan.cfd.solver.Solver`."""
        return solve_with(self, scene, inflow, schedule, seed, progress=progress)

    def summary(self) -> dict[str, Any]:
        """Plain-data options for logs and JSON."""
        return {**self.shared_summary(), "sides": self.sides, "floor": self.floor, "outlet": self.outlet,
                "threads": self.threads,
                "vectorize": self.vectorize, "boundary_kernels": self.boundary_kernels}
