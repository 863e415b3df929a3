"""The paper's two wind-tunnel scenes, built from boxes and vertical cylinders.

World frame of a tunnel scene: x runs downstream from the fan array (x = 0), y across the
test section, z up from the false floor; the fans blow along +x (``wind_from_deg = 270``).

The paper gives only a few dimensions (a 3 m x 3 m test section in front of a fan array,
tests at about 5 m/s; scenario 1: two obstacles of stacked boxes, both 0.5 m wide, 2.2 m
and 1.5 m tall, the taller one tiered; scenario 2: an offset grid of identical circular
cylinders). The rest are our choices, each with its reason:

* Domain 5.0 m long (x) x 3.0 m wide (y) x 3.0 m tall (z): the 3 m x 3 m section, 1 m of
  approach flow before the first obstacle, and 2.35 m (1.6 block heights) of wake behind
  the last one, which leaves room for the CFD outlet buffer downstream of the corridors.
* Scenario 1: the tiered tower is upstream (the paper's flow-informed paths "climb
  upstream of the tiered building and pass over the lower one"): a 0.5 m base block 1.0 m
  tall, a 0.4 m block to 1.7 m and a 0.3 m block to 2.2 m (setbacks of 5 cm a side per
  tier), centred at (1.4, 1.8). The lower obstacle, two stacked 0.5 m x 0.5 m x 0.75 m boxes
  (1.5 m), stands 1.0 m further downstream and 0.7 m across, at (2.4, 1.1), so a straight
  start-goal line crosses both and a planner must choose between going around and over.
* Scenario 2: twelve cylinders 0.3 m in diameter and 1.5 m tall on a staggered grid:
  four columns 0.6 m apart in x from x = 1.0 m, three rows 0.6 m apart in y from
  y = 0.9 m, odd columns shifted 0.3 m across. Spacing of two diameters gives the wake
  interaction of a staggered array; the outermost rows (y = 2.1 m and 2.4 m) are where
  the paper's corridor runs.

Flight corridors and default start / goal points live with the scene's config in
``conf/scenario/``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from windplan.conventions import cell_centres
from windplan.geometry.errors import GeometryError, check_positive
from windplan.geometry.scene import Box, Scene, extrude, grid_shape

TUNNEL_EXTENT: tuple[float, float, float] = (5.0, 3.0, 3.0)
"""Domain size [m] of the wind-tunnel scenes along x, y, z."""

PLANNING_DX: float = 0.125
"""Default spacing [m] of the tunnel scenes: 40 x 24 x 24 cells. A cell is about the size of a
Crazyflie with its prop guards, a CFD run of the scene takes a minute on a CPU, and the
project's dataset puts its tunnel variants on this same grid, so the shipped surrogate
predicts on the grid it was trained on."""

# Solids fill the cells whose centre lies in [lo, hi); a centre exactly on a face (common:
# 5 cm setbacks on a 10 cm grid) must land on the same side whatever the rounding.
_ON_FACE = 1e-9


@dataclass(frozen=True)
class Cylinder:
    """A vertical circular cylinder standing on the floor: centre (x, y) [m], radius [m], height [m]."""

    centre: tuple[float, float]
    radius: float
    height: float

    def as_dict(self) -> dict[str, object]:
        return {"centre": list(self.centre), "radius": self.radius, "height": self.height}


def primitive_scene(
    name: str,
    dx: float,
    boxes: Sequence[Box] = (),
    cylinders: Sequence[Cylinder] = (),
    extent: tuple[float, float, float] = TUNNEL_EXTENT,
) -> Scene:
    """Rasterise boxes and cylinders at cell centres into a scene with its origin at (0, 0, 0).

    Parameters
    ----------
    name
        Scene name.
    dx
        Grid spacing [m].
    boxes, cylinders
        Solids in metres; a cell is solid when its centre lies inside one (half-open at the
        top, so a 1.5 m box at 0.05 m spacing fills exactly 30 layers).
    extent
        Domain size [m] along x, y, z.
    """
    dx = check_positive("dx", dx)
    shape = grid_shape(extent, dx)
    scene_box = Box((0.0, 0.0, 0.0), tuple(n * dx for n in shape))
    occ = np.zeros(shape, dtype=bool)
    xs, ys, zs = (cell_centres(n, dx) for n in shape)
    everything = (slice(None), slice(None))
    for k, box in enumerate(boxes):
        _check_inside(box, scene_box, f"box {k}")
        inx = (xs >= box.lo[0] - _ON_FACE) & (xs < box.hi[0] - _ON_FACE)
        iny = (ys >= box.lo[1] - _ON_FACE) & (ys < box.hi[1] - _ON_FACE)
        extrude(occ, everything, inx[:, None] & iny[None, :], zs, dx, box.lo[2] - _ON_FACE, box.hi[2] - _ON_FACE,
                name=f"box {k} of {name}")
    for k, cyl in enumerate(cylinders):
        r = check_positive(f"cylinder {k} radius", cyl.radius)
        check_positive(f"cylinder {k} height", cyl.height)
        (cx, cy) = cyl.centre
        _check_inside(Box((cx - r, cy - r, 0.0), (cx + r, cy + r, cyl.height)), scene_box, f"cylinder {k}")
        mask = (xs[:, None] - cx) ** 2 + (ys[None, :] - cy) ** 2 <= r * r
        extrude(occ, everything, mask, zs, dx, 0.0, cyl.height, name=f"cylinder {k} of {name}")
    source = {
        "kind": "windtunnel",
        "boxes": [b.as_dict() for b in boxes],
        "cylinders": [c.as_dict() for c in cylinders],
    }
    return Scene(occ, dx, (0.0, 0.0, 0.0), name=name, source=source)


def _check_inside(solid: Box, domain: Box, what: str) -> None:
    lo_ok = all(s >= d - 1e-9 for s, d in zip(solid.lo[:2], domain.lo[:2]))
    hi_ok = all(s <= d + 1e-9 for s, d in zip(solid.hi[:2], domain.hi[:2]))
    if not (lo_ok and hi_ok):
        raise GeometryError(f"{what} {solid} does not fit in the domain {domain}")


def scenario1_solids(offset: tuple[float, float] = (0.0, 0.0), height_scale: float = 1.0) -> list[Box]:
    """The boxes of scenario 1 (tiered 2.2 m tower upstream, 1.5 m block downstream).

    ``offset`` [m] shifts both obstacles; ``height_scale`` stretches every height.
    """
    ox, oy = offset
    h = check_positive("height_scale", height_scale)
    tower = (1.4 + ox, 1.8 + oy)
    block = (2.4 + ox, 1.1 + oy)
    return [
        Box.from_centre(tower, (0.5, 0.5), (0.0, 1.0 * h)),
        Box.from_centre(tower, (0.4, 0.4), (1.0 * h, 1.7 * h)),
        Box.from_centre(tower, (0.3, 0.3), (1.7 * h, 2.2 * h)),
        Box.from_centre(block, (0.5, 0.5), (0.0, 0.75 * h)),
        Box.from_centre(block, (0.5, 0.5), (0.75 * h, 1.5 * h)),
    ]


def scenario2_solids(
    offset: tuple[float, float] = (0.0, 0.0), spacing: float = 0.6, radius: float = 0.15, height: float = 1.5
) -> list[Cylinder]:
    """The staggered cylinder array of scenario 2: 4 columns x 3 rows ``spacing`` [m] apart.

    Odd columns are shifted by half a spacing across; ``offset`` [m] shifts the whole array.
    """
    ox, oy = offset
    return [
        Cylinder((1.0 + spacing * i + ox, 0.9 + spacing * j + spacing / 2 * (i % 2) + oy), radius, height)
        for i in range(4)
        for j in range(3)
    ]


def scenario1(dx: float = PLANNING_DX) -> Scene:
    """Scenario 1 of the paper: a tiered 2.2 m tower and a 1.5 m block of stacked boxes."""
    return primitive_scene("scenario1", dx, boxes=scenario1_solids())


def scenario2(dx: float = PLANNING_DX) -> Scene:
    """Scenario 2 of the paper: an offset (staggered) grid of identical circular cylinders."""
    return primitive_scene("scenario2", dx, cylinders=scenario2_solids())


SCENES: dict[str, Callable[[float], Scene]] = {"scenario1": scenario1, "scenario2": scenario2}
"""Built-in named scenes: name -> builder taking the grid spacing dx [m]."""


def variant(name: str, seed: int, dx: float = PLANNING_DX, extent: tuple[float, float, float] = TUNNEL_EXTENT) -> Scene:
    """A random variant of a built-in scene, for training data (the same ``seed`` gives the same scene).

    ``scenario1``: both obstacles shifted by up to 0.3 m in x and y, heights scaled by 0.8 to 1.1.
    ``scenario2``: the array shifted by up to 0.2 m, spacing 0.5 to 0.7 m, radius 0.12 to 0.18 m,
    height 1.2 to 1.8 m. Every variant keeps 0.5 m of approach flow. A domain ``extent`` [m]
    wider than the tunnel's 3 m centres the solids across it (a dataset grid of another shape).
    """
    rng = np.random.default_rng([int(seed), 7919])
    across = (float(extent[1]) - TUNNEL_EXTENT[1]) / 2
    offset = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)) + across)
    if name == "scenario1":
        solids: dict[str, list] = {"boxes": scenario1_solids(offset, float(rng.uniform(0.8, 1.1)))}
    elif name == "scenario2":
        solids = {"cylinders": scenario2_solids((offset[0] * 2 / 3, (offset[1] - across) * 2 / 3 + across),
                                                float(rng.uniform(0.5, 0.7)),
                                                float(rng.uniform(0.12, 0.18)), float(rng.uniform(1.2, 1.8)))}
    else:
        raise GeometryError(f"unknown built-in scene {name!r}; choose one of {sorted(SCENES)}")
    scene = primitive_scene(f"{name}-v{seed}", dx, extent=extent, **solids)
    return scene.with_occupancy(scene.occupancy, source=dict(scene.source, variant_of=name, seed=int(seed)))


def named_scene(name: str, dx: float = PLANNING_DX) -> Scene:
    """Build a built-in scene by name (``scenario1`` or ``scenario2``)."""
    try:
        builder = SCENES[name]
    except KeyError:
        raise GeometryError(f"unknown built-in scene {name!r}; choose one of {sorted(SCENES)}") from None
    return builder(dx)
