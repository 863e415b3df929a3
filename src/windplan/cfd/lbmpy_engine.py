"""The CPU engine of :mod:`windplan.cfd`: lbmpy / pystencils kernels, D3Q19, SRT + Smagorinsky LES, fp32.

Lattice and boundaries (model frame, wind along +x)
    Populations live in two fp32 arrays of shape ``(nx+2, ny+2, nz+2, 19)`` (one ghost layer,
    ``fzyx`` memory layout so the x loop vectorises), zero-centred (``f - w``) for fp32
    accuracy, incompressible second-order (discrete Hermite) equilibrium. One time step is: periodic copy of the y ghost
    layers (when the sides are periodic), boundary kernels writing into ghost and solid
    cells, then one fused pull-stream + collide kernel. Boundary conditions, all half-way:

    - inlet ``x = 0``: velocity bounce-back (UBB) with the Richards & Hoxey log law, evaluated
      at each link's mid-point height;
    - floor ``z = 0`` and buildings: no-slip bounce-back;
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
boundaries are index lists), so one compilation serves every scene. They are cached on disk
by pystencils (``$PYSTENCILS_CACHE_DIR/cpujit`` or ``~/.cache/pystencils/cpujit``); the module
builder lists fields in a fixed order so the cache also hits in a new process.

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
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.errors import CfdError, EngineUnavailableError
from windplan.cfd.inflow import Inflow
from windplan.cfd.schedule import Schedule
from windplan.cfd.solver import (
    CFD_INSTALL_HINT,
    FlowResult,
    Progress,
    StabilityCheck,
    check_model_domain,
    check_stability,
    model_scene_for,
    solve_with,
)
from windplan.cfd.units import LatticeUnits, check_finite
from windplan.geometry.scene import Scene

SIDES: tuple[str, ...] = ("periodic", "free_slip")
OUTLETS: tuple[str, ...] = ("fixed_density", "extrapolation")
VECTORIZE: tuple[str, ...] = ("auto", "avx512", "avx", "none")
BOUNDARY_KERNELS: tuple[str, ...] = ("fused", "index")

# Cell flags of the padded grid.
_FLUID, _WALL, _INLET, _OUTLET, _TOP, _SOUTH, _NORTH = range(7)


# --- kernel compilation ----------------------------------------------------------------------
def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="ignore") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _resolve_vectorize(choice: str, nx: int | None = None) -> str:
    """``avx512``, ``avx`` or ``none`` for this CPU and ``nx`` cells along x; explicit choices are honoured as given.

    The vectorised x loop runs its last ``nx % lanes`` cells scalar, and a scalar Smagorinsky
    cell costs many vector ones: at 40 cells (the tunnel grids) AVX-512's 16 lanes left 8 cells
    scalar and the stream-collide kernel ran about twice as long as AVX2's 8 lanes, which
    divide 40 (``bench/lbm.py``). So ``auto`` takes AVX-512 where 16 divides ``nx`` (or ``nx``
    is unknown), else AVX2 where 8 divides it, else AVX-512 again.
    """
    if choice != "auto":
        return choice
    flags = _cpu_flags()
    avx2 = {"avx2", "fma"} <= flags
    if "avx512f" in flags:
        return "avx" if nx is not None and nx % 16 and not nx % 8 and avx2 else "avx512"
    if avx2:
        return "avx"
    return "none"


def default_cache_dir() -> Path:
    """Where compiled kernels are kept: ``$PYSTENCILS_CACHE_DIR/cpujit`` or pystencils' user cache."""
    if "PYSTENCILS_CACHE_DIR" in os.environ:
        return Path(os.environ["PYSTENCILS_CACHE_DIR"]) / "cpujit"
    from appdirs import user_cache_dir

    return Path(user_cache_dir("pystencils")) / "cpujit"


def _make_jit(cache_dir: Path) -> Any:
    """A pystencils CPU JIT whose generated module text is the same in every process.

    pystencils 2.0 emits the shape checks of a kernel's fields in ``set`` order, which changes
    with Python's per-process string hashing, so the cached module hash missed in each new
    process (about 15 s of recompiles). Listing the fields sorted by name fixes it.
    """
    from pystencils.jit.cpu import CompilerInfo, CpuJit
    from pystencils.jit.cpu.default_module_builder import DefaultExtensionModuleBuilder

    class _SortedFields:
        def __init__(self, kernel: Any) -> None:
            self._kernel = kernel

        def __getattr__(self, name: str) -> Any:
            return getattr(self._kernel, name)

        def get_fields(self) -> list[Any]:
            return sorted(self._kernel.get_fields(), key=lambda f: f.name)

    class _DeterministicBuilder(DefaultExtensionModuleBuilder):
        def _handle_params(self, kernel: Any) -> Any:
            return super()._handle_params(_SortedFields(kernel))

    cache_dir.mkdir(parents=True, exist_ok=True)
    info = CompilerInfo.get_default()
    builder = _DeterministicBuilder(info) if hasattr(DefaultExtensionModuleBuilder, "_handle_params") else None
    return CpuJit(compiler_info=info, objcache=cache_dir, module_builder=builder)


@dataclass
class _Kernels:
    """Compiled kernels for one (sides, outlet, threads, vectorisation) combination."""

    stream: Callable[..., None]
    stream_sample: Callable[..., None]  # stream + collide that also writes the velocity field
    moments: Callable[..., None]
    accumulate: Callable[..., None]     # velocity field -> fp64 sums of u and u.u
    boundaries: dict[str, tuple[Callable[..., None], np.dtype]]
    planes: dict[str, Callable[..., None]]  # whole-plane boundary kernels: "floor", "top", "outlet" (fixed density)
    stencil: np.ndarray  # (19, 3) int
    weights: np.ndarray  # (19,) float64
    vectorize: str
    threads: int
    compile_time_s: float


_KERNEL_CACHE: dict[tuple[Any, ...], _Kernels] = {}
_KERNEL_LOCK = threading.Lock()


def _inlet_velocity_callback(boundary_data: Any, **_: Any) -> None:
    """Velocity callback handed to lbmpy's UBB.

    A callable velocity makes lbmpy store one velocity per link in the index list (fields
    ``vel_0..2``); :class:`LbmpySimulation` fills those with the log law itself, so lbmpy's
    boundary handling, which would call this, is never used.
    """
    raise RuntimeError("windplan fills the inlet link velocities itself; lbmpy's boundary handling is not used")


def _plane_boundaries(src: Any, fluid: Any, stencil: Any, weights: Any, outlet: str,
                      vector: bool) -> dict[str, tuple[Any, Any, bool]]:
    """Boundaries that cover a whole plane of the padded grid, as pystencils assignments over that plane.

    The floor (no-slip bounce-back, z = 1), the top (free slip, z = nz) and the fixed-density
    outlet (anti-bounce-back, x = nx) give every fluid cell of their plane the same five links,
    so one kernel over the plane needs no index list, and the outlet computes each cell's
    velocity once instead of once per link. Each link writes the value lbmpy's index-list kernel
    of the same boundary writes (:func:`_build_kernels`' ``boundaries``); the outlet only sums the
    velocity in another order (fp32 round-off). Solid cells (``fluid`` = 0) write nothing, so the
    values inside buildings (finite: solid cells relax with tau = 1), which the free-slip and extrapolation kernels read next to a building
    that touches their boundary, stay those of the index-list kernels. The outlet's links into
    the floor and top ghost planes, which lbmpy gives to those boundaries, are overwritten by the
    floor and top kernels after it. Returns name -> (assignments, iteration slice, vectorised).
    """
    import pystencils as ps
    import sympy as sp

    dirs = [tuple(int(c) for c in d) for d in stencil]
    inv = [dirs.index(tuple(-c for c in d)) for d in dirs]

    def link(d: tuple[int, ...], i: int, value: Any) -> Any:
        # m v + (1 - m) t with m = 1 or 0 is exactly v or t for finite values, and vectorises (a select does not).
        target = src[d](inv[i])
        return ps.Assignment(target, fluid.center * value + (1 - fluid.center) * target)

    out: dict[str, tuple[Any, Any, bool]] = {}
    floor = [link(d, i, src.center(i)) for i, d in enumerate(dirs) if d[2] == -1]
    out["floor"] = (ps.AssignmentCollection(floor), ps.make_slice[1:-1, 1:-1, 1:2], vector)
    # Free slip: the population leaving upwards comes back with its z component reversed, from the
    # tangential neighbour it would have reached (lbmpy's FreeSlip with normal -z).
    top = [link(d, i, src[d[0], d[1], 0](dirs.index((-d[0], -d[1], 1)))) for i, d in enumerate(dirs) if d[2] == 1]
    out["top"] = (ps.AssignmentCollection(top), ps.make_slice[1:-1, 1:-1, -2:-1], vector)
    if outlet == "fixed_density":
        # f_inv(x + c_i) = 2 w_i (9/2 (c_i.u)^2 - 3/2 u^2) - f_i(x): zero-centred populations at rho = 1, u = sum_i c_i f_i.
        u = sp.symbols("outlet_u_:3")
        usq = sp.Symbol("outlet_usq")
        sub = [ps.Assignment(u[a], sum(d[a] * src.center(i) for i, d in enumerate(dirs) if d[a] != 0)) for a in range(3)]
        sub.append(ps.Assignment(usq, u[0] ** 2 + u[1] ** 2 + u[2] ** 2))
        main = []
        for i, d in enumerate(dirs):
            if d[0] == 1:
                cu = sum(d[a] * u[a] for a in range(3) if d[a] != 0)
                w = sp.nsimplify(weights[i])
                main.append(link(d, i, 2 * w * (sp.Rational(9, 2) * cu ** 2 - sp.Rational(3, 2) * usq) - src.center(i)))
        # One cell across: the x loop (the vectorised one) has length 1, so the kernel is scalar.
        out["outlet"] = (ps.AssignmentCollection(main, subexpressions=sub), ps.make_slice[-2:-1, 1:-1, 1:-1], False)
    return out


def _build_kernels(sides: str, outlet: str, threads: int, vectorize: str, cache_dir: Path) -> _Kernels:
    import pystencils as ps
    import sympy as sp
    from lbmpy import LBMConfig, LBMOptimisation, LBStencil, Method, Stencil, SubgridScaleModel
    from lbmpy.boundaries import UBB, FixedDensity, FreeSlip, NoSlip, SimpleExtrapolationOutflow
    from lbmpy.boundaries.boundaryhandling import create_lattice_boltzmann_boundary_kernel
    from lbmpy.creationfunctions import create_lb_update_rule
    from pystencils.boundaries.createindexlist import numpy_data_type_for_boundary_object
    from pystencils.codegen.config import CpuOptions, OpenMpOptions

    t0 = time.perf_counter()
    jit = _make_jit(cache_dir)
    stencil = LBStencil(Stencil.D3Q19)
    q = stencil.Q
    src, dst = ps.fields(f"src({q}), dst({q}): float32[3D]", layout="fzyx")
    omega_field = ps.fields("omega_field: float32[3D]", layout="fzyx")
    rho_field = ps.fields("rho: float32[3D]", layout="fzyx")
    fluid_field = ps.fields("fluid: float32[3D]", layout="fzyx")
    vel_field = ps.fields("vel(3): float32[3D]", layout="fzyx")
    sum_u, sum_uu = ps.fields("sum_u(3), sum_uu: float64[3D]", layout="fzyx")

    # The relaxation rate is a per-cell field (physical value, sponge ramp, tame solids) and
    # the Smagorinsky constant a run-time scalar: neither is compiled in.
    omega, c_smag = sp.Symbol("omega"), sp.Symbol("smagorinsky_constant")
    # The discrete second-order equilibrium, not lbmpy's default moments of the continuous
    # Maxwellian: on D3Q19 those differ in the non-hydrodynamic moments, which SRT at tau -> 0.5
    # leaves undamped; seeded by the initial noise they grew downstream into grid-scale
    # unsteadiness (empty-channel k 0.005 -> 2 m^2/s^2 over 40 cells; 1e-5 with this one). It
    # is also the equilibrium that _equilibrium initialises with, and XLB's.
    config = LBMConfig(stencil=stencil, method=Method.SRT, relaxation_rate=omega, compressible=False,
                       zero_centered=True, continuous_equilibrium=False,
                       subgrid_scale_model=(SubgridScaleModel.SMAGORINSKY, c_smag))
    update = create_lb_update_rule(lbm_config=config,
                                   lbm_optimisation=LBMOptimisation(symbolic_field=src, symbolic_temporary_field=dst))
    method = update.method
    update = update.new_with_substitutions({omega: omega_field.center})

    def kernel_config(vector: bool, **extra: Any) -> Any:
        cfg = ps.CreateKernelConfig(default_dtype="float32", jit=jit, **extra)
        cfg.cpu = CpuOptions(openmp=OpenMpOptions(enable=True, num_threads=threads))
        if vector:
            cfg.cpu.vectorize.enable = True
            cfg.cpu.vectorize.assume_inner_stride_one = True
        return cfg

    target = {"avx512": ps.Target.X86_AVX512, "avx": ps.Target.X86_AVX, "none": ps.Target.GenericCPU}[vectorize]
    stream = ps.create_kernel(update, kernel_config(vectorize != "none", target=target, ghost_layers=1,
                                                    function_name="windplan_stream_collide")).compile()
    # The same step, also storing the velocity it computed from the pulled populations: the
    # collision conserves momentum, so it is the velocity of the new state (to fp32 round-off).
    u_step = method.conserved_quantity_computation.velocity_symbols
    sample_update = ps.AssignmentCollection(
        list(update.main_assignments) + [ps.Assignment(vel_field.center(i), u_step[i]) for i in range(3)],
        subexpressions=list(update.subexpressions))
    stream_sample = ps.create_kernel(sample_update, kernel_config(vectorize != "none", target=target, ghost_layers=1,
                                                                  function_name="windplan_stream_collide_sample"))
    stream_sample = stream_sample.compile()

    cqc = method.conserved_quantity_computation
    moment_eqs = cqc.output_equations_from_pdfs(src.center_vector,
                                                {"density": rho_field.center, "velocity": vel_field.center_vector})
    moments = ps.create_kernel(moment_eqs, kernel_config(False, ghost_layers=1,
                                                         function_name="windplan_moments")).compile()

    u64 = sp.symbols("avg_u64_:3")
    acc_sub = [ps.Assignment(u64[i], ps.tcast(vel_field.center(i), "float64")) for i in range(3)]
    acc_main = [ps.Assignment(sum_u.center(i), sum_u.center(i) + u64[i]) for i in range(3)]
    acc_main.append(ps.Assignment(sum_uu.center, sum_uu.center + (u64[0] * u64[0] + u64[1] * u64[1] + u64[2] * u64[2])))
    acc = ps.AssignmentCollection(acc_main, subexpressions=acc_sub)
    # fp64 sums of fp32 velocities: lanes sized for the fp64 registers (8 with AVX-512, 4 with AVX2).
    acc_cfg = kernel_config(vectorize != "none", target=target, ghost_layers=1,
                            function_name="windplan_accumulate_velocity")
    if vectorize != "none":
        acc_cfg.cpu.vectorize.lanes = 8 if vectorize == "avx512" else 4
    accumulate = ps.create_kernel(acc, acc_cfg).compile()

    objects: dict[str, Any] = {
        "wall": NoSlip("wall"),
        "inlet": UBB(_inlet_velocity_callback, dim=3, data_type="float32", name="inlet"),
        "top": FreeSlip(stencil, normal_direction=(0, 0, -1), name="top"),
        "outlet": FixedDensity(1.0, name="outlet") if outlet == "fixed_density"
        else SimpleExtrapolationOutflow((1, 0, 0), stencil, name="outlet"),
    }
    if sides == "free_slip":
        objects["south"] = FreeSlip(stencil, normal_direction=(0, 1, 0), name="south")
        objects["north"] = FreeSlip(stencil, normal_direction=(0, -1, 0), name="north")
    boundaries: dict[str, tuple[Callable[..., None], np.dtype]] = {}
    for name, obj in objects.items():
        dtype = numpy_data_type_for_boundary_object(obj, 3)
        index_field = ps.Field.create_generic("indexField", spatial_dimensions=1, field_type=ps.FieldType.INDEXED,
                                              dtype=dtype)
        kern = create_lattice_boltzmann_boundary_kernel(
            src, index_field, method, obj, target=ps.Target.GenericCPU, default_dtype="float32", jit=jit,
            cpu=CpuOptions(openmp=OpenMpOptions(enable=True, num_threads=threads)),
            function_name=f"windplan_boundary_{name}_{outlet if name == 'outlet' else 'std'}")
        boundaries[name] = (kern.compile(), dtype)

    def plane_config(vector: bool, iteration_slice: Any, name: str) -> Any:
        # Each plane kernel reads one plane and writes the ghost plane beside it: no iteration
        # reads what another writes, which pystencils cannot prove for neighbour writes.
        return kernel_config(vector, target=target if vector else ps.Target.GenericCPU, iteration_slice=iteration_slice,
                             skip_independence_check=True, function_name=name)

    planes = {name: ps.create_kernel(assignments, plane_config(vector, sl, f"windplan_plane_{name}")).compile()
              for name, (assignments, sl, vector) in _plane_boundaries(src, fluid_field, stencil, method.weights, outlet,
                                                                         vectorize != "none").items()}

    return _Kernels(stream=stream, stream_sample=stream_sample, moments=moments, accumulate=accumulate,
                    boundaries=boundaries, planes=planes,
                    stencil=np.array(stencil, dtype=np.int64), weights=np.array([float(w) for w in method.weights]),
                    vectorize=vectorize, threads=threads, compile_time_s=time.perf_counter() - t0)


def load_kernels(sides: str = "periodic", outlet: str = "fixed_density", threads: int | None = None,
                 vectorize: str = "auto", cache_dir: str | Path | None = None, nx: int | None = None) -> _Kernels:
    """Compiled kernels (memoised per process, cached on disk across processes); ``nx`` steers ``auto`` vectorisation."""
    threads = _resolve_threads(threads)
    vec = _resolve_vectorize(vectorize, nx)
    cdir = Path(cache_dir) / "cpujit" if cache_dir is not None else default_cache_dir()
    key = (sides, outlet, threads, vec, str(cdir))
    with _KERNEL_LOCK:
        if key not in _KERNEL_CACHE:
            try:
                _KERNEL_CACHE[key] = _build_kernels(sides, outlet, threads, vec, cdir)
            except ImportError as exc:  # pragma: no cover - depends on the environment
                raise EngineUnavailableError(
                    f"the lbmpy engine could not import {exc.name or exc}: run `{CFD_INSTALL_HINT}`") from exc
        return _KERNEL_CACHE[key]


def _resolve_threads(threads: int | None) -> int:
    if threads is None:
        env = os.environ.get("OMP_NUM_THREADS", "")
        if env.strip().isdigit() and int(env) > 0:
            return int(env)
        return max(1, min(2, os.cpu_count() or 1))
    if isinstance(threads, bool) or int(threads) != threads or int(threads) < 1:
        raise CfdError(f"threads must be a positive integer, got {threads!r}")
    return int(threads)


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
        self.fluid = ~model_scene.occupancy
        self._periodic = solver.sides == "periodic"

        self.src = _padded(self.shape, 19, np.float32)
        self.dst = _padded(self.shape, 19, np.float32)
        self.omega = _padded(self.shape, 1, np.float32)
        self.fluid_mask = _padded(self.shape, 1, np.float32)  # 1 in fluid cells: the plane boundary kernels' links
        self.fluid_mask[1:-1, 1:-1, 1:-1] = self.fluid
        self.rho = _padded(self.shape, 1, np.float32)
        self.vel = _padded(self.shape, 3, np.float32)
        self.sum_u = _padded(self.shape, 3, np.float64)
        self.sum_uu = _padded(self.shape, 1, np.float64)  # sum of u.u = u^2 + v^2 + w^2

        self._set_relaxation()
        self._initialise(seed)
        self._set_boundaries()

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
        self._plane_calls: list[Callable[..., None]] = [planes[n] for n in ("outlet", "floor", "top") if n in planes]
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
                "links": self.link_counts, "kernel_load_s": self.kernels.compile_time_s}

    def averages(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean velocity ``(3, nx, ny, nz)`` and TKE ``(nx, ny, nz)`` in lattice units (float64)."""
        if self.samples == 0:
            raise CfdError("no samples have been accumulated")
        n = float(self.samples)
        mean = self.sum_u[1:-1, 1:-1, 1:-1] / n
        # k = 1/2 (<u.u> - <u>.<u>); round-off can leave it a hair below 0 in steady cells.
        tke = 0.5 * np.maximum(self.sum_uu[1:-1, 1:-1, 1:-1] / n - (mean * mean).sum(axis=-1), 0.0)
        return np.moveaxis(mean, -1, 0), tke


# --- the solver ----------------------------------------------------------------------------------
@dataclass
class LbmpySolver:
    """CPU Lattice-Boltzmann engine (lbmpy): D3Q19 SRT + Smagorinsky LES, fp32, vectorised, OpenMP.

    Parameters
    ----------
    smagorinsky
        Smagorinsky constant C (0.2 was stable at city scale here; 0 switches the LES off).
    sides
        ``"periodic"`` or ``"free_slip"`` lateral boundaries (y = 0 and y = ny).
    outlet
        ``"fixed_density"`` (rho = 1, default) or ``"extrapolation"``.
    buffer_cells
        Sponge length [cells] before the outlet; None picks ``clip(nx // 8, 4, 32)``; 0 disables.
    sponge_tau
        Relaxation time reached at the outlet plane (molecular part; the LES adds to it).
    inlet_clearance
        Planes at the inlet that must be free of buildings (0 disables the check).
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
    initial_noise
        Amplitude of the seeded Gaussian perturbation of the initial velocity, as a fraction of
        the inlet's top lattice speed.
    max_lattice_velocity
        Peak lattice speed above which a run is rejected.
    density_bounds
        Allowed range of the lattice density in fluid cells.
    max_density_drift
        Allowed deviation of the mean fluid density from 1.
    cache_dir
        Kernel cache root (``<cache_dir>/cpujit``); None uses ``PYSTENCILS_CACHE_DIR`` or the user cache.
    """

    smagorinsky: float = 0.2
    sides: str = "periodic"
    outlet: str = "fixed_density"
    buffer_cells: int | None = None
    sponge_tau: float = 1.0
    inlet_clearance: int = 1
    threads: int | None = None
    vectorize: str = "auto"
    boundary_kernels: str = "fused"
    initial_noise: float = 0.01
    max_lattice_velocity: float = 0.3
    density_bounds: tuple[float, float] = (0.8, 1.2)
    max_density_drift: float = 0.05
    cache_dir: str | Path | None = None
    name: str = field(default="lbmpy", init=False)

    def __post_init__(self) -> None:
        self.smagorinsky = check_finite("smagorinsky", self.smagorinsky, minimum=0.0)
        if self.sides not in SIDES:
            raise CfdError(f"sides must be one of {SIDES}, got {self.sides!r}")
        if self.outlet not in OUTLETS:
            raise CfdError(f"outlet must be one of {OUTLETS}, got {self.outlet!r}")
        if self.vectorize not in VECTORIZE:
            raise CfdError(f"vectorize must be one of {VECTORIZE}, got {self.vectorize!r}")
        if self.boundary_kernels not in BOUNDARY_KERNELS:
            raise CfdError(f"boundary_kernels must be one of {BOUNDARY_KERNELS}, got {self.boundary_kernels!r}")
        if self.buffer_cells is not None and (isinstance(self.buffer_cells, bool) or int(self.buffer_cells) < 0):
            raise CfdError(f"buffer_cells must be None or a non-negative integer, got {self.buffer_cells!r}")
        if int(self.inlet_clearance) < 0:
            raise CfdError(f"inlet_clearance must be >= 0, got {self.inlet_clearance!r}")
        self.sponge_tau = check_finite("sponge_tau", self.sponge_tau, minimum=0.5, strict=True)
        self.initial_noise = check_finite("initial_noise", self.initial_noise, minimum=0.0)
        self.max_lattice_velocity = check_finite("max_lattice_velocity", self.max_lattice_velocity, minimum=0.0,
                                                 strict=True)
        lo, hi = (check_finite("density bound", b, minimum=0.0) for b in self.density_bounds)
        if not lo < 1.0 < hi:
            raise CfdError(f"density_bounds must enclose 1, got {self.density_bounds!r}")
        self.density_bounds = (lo, hi)
        self.max_density_drift = check_finite("max_density_drift", self.max_density_drift, minimum=0.0, strict=True)
        self.threads = _resolve_threads(self.threads)

    def buffer_cells_for(self, nx: int) -> int:
        """Sponge length [cells] used on a grid of ``nx`` cells along the wind."""
        if self.buffer_cells is None:
            return int(np.clip(nx // 8, 4, 32))
        return int(self.buffer_cells)

    def kernels(self, nx: int | None = None) -> _Kernels:
        """The compiled kernels of this configuration for grids of ``nx`` cells along x (compiled or loaded on first use)."""
        return load_kernels(self.sides, self.outlet, self.threads, self.vectorize, self.cache_dir, nx)

    def model_scene(self, scene: Scene, inflow: Inflow) -> Scene:
        """``scene`` rotated into the model frame of ``inflow``, checked against the inlet and the sponge."""
        model = model_scene_for(scene, inflow)
        check_model_domain(model, self.buffer_cells_for(model.shape[0]), int(self.inlet_clearance))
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
        return {"smagorinsky": self.smagorinsky, "sides": self.sides, "outlet": self.outlet,
                "buffer_cells": self.buffer_cells, "sponge_tau": self.sponge_tau,
                "inlet_clearance": int(self.inlet_clearance), "threads": self.threads, "vectorize": self.vectorize,
                "boundary_kernels": self.boundary_kernels, "initial_noise": self.initial_noise,
                "max_lattice_velocity": self.max_lattice_velocity, "density_bounds": list(self.density_bounds), "max_density_drift": self.max_density_drift}
