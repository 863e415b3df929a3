"""Geometry speed: rasterising a paper-sized OSM tile and the signed distance field.

    python bench/geometry.py [--repeats 10]

Rasterises the densest 500 m Helsinki tile into 256 x 256 x 80 cells at 4 m (the paper's
volume), then times the signed distance field of that tile with both EDT back-ends in the
same process and prints their ratio (machines here are noisy: compare ratios, not seconds).
Goals: rasterise <= 50 ms, SDF <= 1.5 s on 2 cores.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from windplan.checks import ArgumentParser, argument
from windplan.geometry.osm import load_buildings
from windplan.geometry.sdf import signed_distance
from windplan.geometry.tiles import cut_tile, densest_centre

DATA = Path(__file__).resolve().parents[1] / "data" / "osm"


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time [s] of ``fn()`` over ``repeats`` calls after one warm-up, and its last result."""
    result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def main() -> None:
    parser = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=argument(minimum=1, integer=True), default=10)
    args = parser.parse_args()

    t0 = time.perf_counter()
    buildings, report = load_buildings(DATA / "helsinki_centre.osm.pbf")
    load_s = time.perf_counter() - t0
    centre = densest_centre(buildings, 500.0, extent=report.extent)
    cut = lambda: cut_tile(buildings, report.crs, centre, 500.0, 4.0, (256, 256, 80), report=report)
    cut_oblique = lambda: cut_tile(buildings, report.crs, centre, 500.0, 4.0, (256, 256, 80),
                                   wind_from_deg=225.0, report=report)
    raster_s, scene = timed(cut, args.repeats)
    raster_oblique_s, _ = timed(cut_oblique, args.repeats)
    sdf_repeats = max(1, args.repeats // 3)
    edt_s, _ = timed(lambda: signed_distance(scene.occupancy, scene.dx, method="edt"), sdf_repeats)
    scipy_s, _ = timed(lambda: signed_distance(scene.occupancy, scene.dx, method="scipy"), sdf_repeats)

    print(f"Helsinki: {len(buildings)} buildings loaded in {load_s:.2f} s; densest tile at "
          f"({centre[0]:.0f}, {centre[1]:.0f}) {report.crs}, plan-area fraction {scene.plan_area_fraction():.3f}, "
          f"{int(scene.occupancy.sum())} solid cells")
    print(f"{'step':<40}{'median [s]':>12}{'goal [s]':>10}{'ratio to goal':>15}")
    rows = [
        ("rasterise 500 m tile, 256x256x80 @ 4 m", raster_s, 0.050),
        ("rasterise, rotated (wind from 225)", raster_oblique_s, 0.050),
        ("SDF, edt package", edt_s, 1.5),
        ("SDF, scipy.ndimage", scipy_s, 1.5),
    ]
    for label, seconds, goal in rows:
        print(f"{label:<40}{seconds:>12.4f}{goal:>10.3f}{seconds / goal:>15.2f}")
    print(f"scipy / edt SDF time ratio: {scipy_s / edt_s:.2f} (the default is edt)")


if __name__ == "__main__":
    main()
