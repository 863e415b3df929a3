"""The cflib backend: fly a plan on a Crazyflie, probe one, or list what a flight would send."""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from windplan.flight.cflib.flight import Flight
from windplan.flight.cflib.link import Link, cflib_modules, check_radio
from windplan.flight.cflib.mocap import start_mocap
from windplan.flight.cflib.options import CflibOptions
from windplan.flight.cflib.sequence import (
    Preflight,
    flight_meta,
    flight_sequence,
    ground_problem,
    planned_commands,
    preflight,
)
from windplan.flight.errors import FlightError
from windplan.flight.log import FlightLog
from windplan.planning import Plan
from windplan.planning.crazyflie import PIECE_BYTES, TRAJECTORY_MEMORY_BYTES, pack_poly4d
from windplan.planning.errors import PlanningError


class CflibBackend:
    """Flies plans on a Crazyflie with the firmware's high-level commander (see :mod:`windplan.flight.cflib`).

    Parameters
    ----------
    options
        Link, motion capture, fail-safe thresholds and timings (:class:`CflibOptions`, validated
        when made); the defaults when None.
    """

    name = "cflib"

    def __init__(self, options: CflibOptions | None = None) -> None:
        if options is not None and not isinstance(options, CflibOptions):
            raise FlightError(f"options must be CflibOptions, got {type(options).__name__}")
        self.options = options if options is not None else CflibOptions()

    @property
    def dry_run(self) -> bool:
        """True when :meth:`fly` only checks and lists (``options.dry_run``)."""
        return self.options.dry_run

    def preflight(self, plan: Plan) -> Preflight:
        """Refuse a plan without pieces, leaving the fence, or overflowing the nominal memory (FlightError)."""
        return preflight(plan, self.options)

    def fly(self, plan: Plan, *, trial: int = 0, seed: int = 0) -> FlightLog:
        """Fly ``plan`` once (``seed`` is recorded; nothing here is random). See :mod:`windplan.flight.cflib`."""
        o = self.options
        pre = preflight(plan, o)
        if o.dry_run:
            return self._dry_run(plan, pre, trial, seed)
        cf_lib = cflib_modules()
        check_radio(o.uri)
        mocap = start_mocap(o)
        try:
            ground = mocap.wait_tracked(o.mocap_timeout_s)
            return Flight(o, cf_lib, mocap, plan, pre, ground, trial, seed).run()
        finally:
            mocap.stop()

    def probe(self) -> dict[str, Any]:
        """Connect (no motors, no writes) and report protocol, trajectory memory, parameters and battery."""
        cf_lib = cflib_modules()
        check_radio(self.options.uri)
        link = Link(self.options, cf_lib)
        try:
            link.connect()
            mem = link.trajectory_memory()
            names = ("stabilizer.controller", "stabilizer.estimator", "kalman.resetEstimation",
                     "locSrv.extQuatStdDev", "commander.enHighLevel")
            return {"uri": self.options.uri, "protocol_version": link.cf.platform.get_protocol_version(),
                    "trajectory_memory_bytes": int(mem.size), "trajectory_memory_pieces": int(mem.size) // PIECE_BYTES,
                    "params": {n: link.has_param(n) for n in names},
                    "values": {n: link.cf.param.get_value(n) for n in names if link.has_param(n)}}
        finally:
            link.close()

    def _dry_run(self, plan: Plan, pre: Preflight, trial: int, seed: int) -> FlightLog:
        o = self.options
        try:
            blob = pack_poly4d(pre.pieces_mocap)
        except PlanningError as exc:
            raise FlightError(str(exc)) from None
        meta = flight_meta(o, plan, pre, trial, seed)
        ground_source = "nominal: the plan's start above the floor"
        ground = np.array([pre.start_mocap[0], pre.start_mocap[1], plan.origin[2] - o.frame_offset[2]])
        if o.dry_run_mocap:
            mocap = start_mocap(o)
            try:
                ground = mocap.wait_tracked(o.mocap_timeout_s)
                meta["mocap"].update(frames=mocap.frames, rate_hz=mocap.rate_hz())
                ground_source = "motion capture"
            finally:
                mocap.stop()
        seq = flight_sequence(o, pre, ground)
        problem = ground_problem(o, pre, seq)
        if problem:
            raise FlightError(problem)
        meta.update(dry_run=True, commands=planned_commands(o, pre, seq), ground_source=ground_source,
                    takeoff_spot=seq["ground"].tolist(), timeline=seq["timeline"],
                    upload={"pieces": len(pre.pieces_mocap), "bytes": len(blob), "memory_bytes": TRAJECTORY_MEMORY_BYTES,
                            "free_bytes": TRAJECTORY_MEMORY_BYTES - len(blob), "crc32": zlib.crc32(blob)})
        empty3 = np.zeros((0, 3))
        return FlightLog(t=np.zeros(0), position=empty3, velocity=empty3, attitude=np.zeros((0, 4)),
                         angular_velocity=empty3, target=empty3, events=[], meta=meta)
