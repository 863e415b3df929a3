"""The geofence: the box a flight must stay in, from the plan's corridor and the scene's extent.

The fence is the plan's corridor (or, without one, the planning grid) grown by
``margin_m`` on every side and then clipped to the grid, i.e. to the walls, floor and
ceiling of the scene. A plan whose trajectory or Poly4D pieces (what a vehicle flies, see
:attr:`windplan.planning.Plan.reference`) leave the fence is refused before take-off, by
:meth:`Geofence.check_plan`, the one check every backend runs; a vehicle that leaves it in
flight lands (see the backends).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windplan.checks import check_number
from windplan.errors import plain
from windplan.flight.errors import FlightError
from windplan.geometry.scene import Box
from windplan.planning import Plan

#: [m] The default growth of the corridor (every backend's and fly.py's ``geofence_margin_m``): a few times the
#: tracking error a small quadrotor flies in gusty air, so a fence breach means a failure, not noise.
DEFAULT_MARGIN_M = 0.3

@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box [m] in the world frame."""

    box: Box

    @classmethod
    def for_plan(cls, plan: Plan, margin_m: float) -> Geofence:
        """Corridor (or grid) grown by ``margin_m`` [m], clipped to the planning grid."""
        margin_m = check_number(margin_m, "geofence margin", minimum=0, unit="m", error=FlightError)
        grid_lo = np.asarray(plan.origin, float)
        grid_hi = grid_lo + np.asarray(plan.shape, float) * plan.dx
        if plan.corridor is None:
            lo, hi = grid_lo, grid_hi
        else:
            lo = np.maximum(np.asarray(plan.corridor.lo) - margin_m, grid_lo)
            hi = np.minimum(np.asarray(plan.corridor.hi) + margin_m, grid_hi)
        return cls(Box(tuple(lo), tuple(hi)))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Mask of the points ``(..., 3)`` [m] inside the fence."""
        return self.box.contains(points)

    def excess(self, points: np.ndarray) -> np.ndarray:
        """How far [m] each point ``(..., 3)`` lies outside the fence (0 inside)."""
        p = np.asarray(points, float)
        out = np.maximum(np.asarray(self.box.lo) - p, 0.0) + np.maximum(p - np.asarray(self.box.hi), 0.0)
        return np.linalg.norm(out, axis=-1)

    def check_plan(self, plan: Plan, dt: float = 0.01) -> None:
        """Refuse a plan whose trajectory, or whose Poly4D pieces when it has them, leave the fence,
        saying which, where, when and by how much (FlightError)."""
        curves = [("the trajectory leaves", plan.trajectory)]
        if plan.poly4d:
            curves.append(("the plan's Poly4D pieces (what the vehicle flies) leave", plan.reference))
        for what, curve in curves:
            t, pos = curve.sample(dt)
            excess = self.excess(pos)
            if excess.max() > 0:
                i = int(np.argmax(excess))
                raise FlightError(
                    f"{what} the geofence {self.box} by {excess[i]:.3f} m "
                    f"at t={t[i]:.2f} s, position {plain(np.round(pos[i], 3))}; refusing to fly")
