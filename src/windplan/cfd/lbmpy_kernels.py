"""The lbmpy engine's kernels: generated with lbmpy / pystencils, compiled once, cached on disk.

Kernels do not depend on the grid size or geometry (field shapes are run-time arguments and
boundaries are index lists), so one compilation serves every scene; :func:`load_kernels`
memoises them per process and pystencils caches them on disk across processes. The engine
that runs them is :mod:`windplan.cfd.lbmpy_engine`.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from windplan.cfd.errors import CFD_INSTALL_HINT, CfdError, EngineUnavailableError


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
    """``avx512``, ``avx`` or ``none`` for this CPU; explicit choices are honoured as given.

    ``auto`` takes AVX2 wherever the CPU has it. The stream-collide kernel is memory-bound at
    AVX2 width: at 64 x 64 x 32 on this machine's AMD EPYC it ran 114 MLUPS with AVX2 against 78
    with AVX-512 (which this core executes in two 256-bit halves), the AVX2 figure being 87 % of
    what a numpy copy moves here (20.5 GB/s read + write at 156 bytes per update), so wider
    vectors cannot win much even where they are native; and AVX2's 8 lanes leave at most as
    many cells of the x loop scalar as AVX-512's 16 (at 40 cells, the tunnel grids, AVX-512 left
    8 scalar and ran about twice as long). ``nx`` is accepted for callers that know it.
    """
    if choice != "auto":
        return choice
    flags = _cpu_flags()
    if {"avx2", "fma"} <= flags:
        return "avx"
    if "avx512f" in flags:
        return "avx512"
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
    # whole-plane boundary kernels: "floor", "top", "outlet" (fixed density), and the wall-modelled
    # floor's "floor_slip" and "floor_stress"
    planes: dict[str, Callable[..., None]]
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
    # The wall-modelled floor's slip part: specular reflection, as the top but mirrored; where the
    # tangential neighbour it reflects from is not fluid (a building, the inlet or outlet ghost), the
    # link bounces back instead, as at any other corner of a wall.
    slip = []
    for i, d in enumerate(dirs):
        if d[2] != -1:
            continue
        mirror = src[d[0], d[1], 0](dirs.index((-d[0], -d[1], -1)))
        t = fluid[d[0], d[1], 0]
        slip.append(link(d, i, t * mirror + (1 - t) * src.center(i)))
    out["floor_slip"] = (ps.AssignmentCollection(slip), ps.make_slice[1:-1, 1:-1, 1:2], vector)
    # Its stress part (Schumann's equilibrium wall model): the log law's wall stress for the first
    # cell's tangential velocity, tau_w = C |u_t| u_t with C = (kappa / ln(z1 / z0))^2 (the run-time
    # scalar ``wall_drag``), taken out of that cell as a body force; the populations gain the
    # momentum -tau_w / dz through f_i += 3 w_i c_i . F (first order; no mass).
    ut = sp.symbols("wall_u_:2")
    speed = sp.Symbol("wall_speed")
    drag = sp.Symbol("wall_drag")
    above = src[0, 0, 1]
    sub = [ps.Assignment(ut[a], sum(d[a] * above(i) for i, d in enumerate(dirs) if d[a] != 0)) for a in range(2)]
    sub.append(ps.Assignment(speed, sp.sqrt(ut[0] ** 2 + ut[1] ** 2)))
    force = [-drag * speed * ut[0], -drag * speed * ut[1]]
    stress = []
    for i, d in enumerate(dirs):
        if d[0] == 0 and d[1] == 0:
            continue
        w = sp.nsimplify(weights[i])
        gain = 3 * w * (d[0] * force[0] + d[1] * force[1])
        stress.append(ps.Assignment(src.center(i), src.center(i) + fluid.center * gain))
    out["floor_stress"] = (ps.AssignmentCollection(stress, subexpressions=sub), ps.make_slice[1:-1, 1:-1, 1:2],
                           vector)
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
