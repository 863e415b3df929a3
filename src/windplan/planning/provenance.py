"""Where a plan came from: a typed record with its own JSON schema version (:class:`Provenance`).

``fly.py`` and the map exports read a plan's wind case, scoring weights, CFD wind and tile
frame from this record, never by guessing at string keys. In a plan file it is the
``provenance`` object::

    {"schema": "windplan.plan-provenance", "version": 1, "scenario": "scenario1", "source": "cfd", ...}

with every field of :class:`Provenance` present (``null`` where it does not apply). A record
of another schema or version, one that lacks a field or holds an unknown one, is refused in
one line that names it. Plans written before the record existed (plan format version 1)
carried a free ``source`` dict with the same keys; :meth:`Provenance.from_legacy` reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from windplan.challenge.vehicle import VehicleModel
from windplan.challenge.weights import ChallengeWeights
from windplan.planning.errors import PlanningError

PROVENANCE_SCHEMA = "windplan.plan-provenance"
PROVENANCE_VERSION = 1
#: Keys of the free provenance dict of version-1 plan files that the record has no field for (not needed).
_LEGACY_IGNORED = ("local_frame", "plan_file")


@dataclass(frozen=True)
class Provenance:
    """What a plan was planned on and how it is to be flown and scored.

    Attributes
    ----------
    scenario
        The scene's name.
    scenario_option
        What to pass as ``scenario=`` to get the scene back (``helsinki``), for messages.
    source
        The planning source (``surrogate``, ``cfd``, ``naive``) or a study plan's label.
    challenge
        The challenge of the plan's cost: ``"paper"`` or ``"vehicle"``; it says what :attr:`Plan.weights`
        holds (the paper's weights or the vehicle's coefficients).
    speed, wind_from_deg
        The wind case: incident speed [m/s] and meteorological direction [deg].
    informed_weights
        The paper's informed weights, with which every flight of the plan is scored.
    cfd_flow
        The CFD wind shard of the wind case (where ``fly.py`` reads the wind the flights meet).
    checkpoint
        The surrogate checkpoint of a surrogate plan.
    vehicle, calibration
        The vehicle model and calibration file of a vehicle-aware plan.
    crs, tile_centre_xy, tile_centre_lonlat
        For a map tile: its projected CRS, and its centre in it [m] and in WGS 84 [deg] (the
        tile-local frame's origin: x east, y north of it [m], z above the ground).
    wind_compensation
        Mean weight of the wind compensation over the flight (set by
        :func:`~windplan.planning.plan_flight` for a compensated plan), else None.
    """

    scenario: str | None = None
    scenario_option: str | None = None
    source: str | None = None
    challenge: str | None = None
    speed: float | None = None
    wind_from_deg: float | None = None
    informed_weights: ChallengeWeights | None = None
    cfd_flow: str | None = None
    checkpoint: str | None = None
    vehicle: VehicleModel | None = None
    calibration: str | None = None
    crs: str | None = None
    tile_centre_xy: tuple[float, float] | None = None
    tile_centre_lonlat: tuple[float, float] | None = None
    wind_compensation: float | None = None

    def with_(self, **changes: Any) -> Provenance:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: schema, version and every field (plain data)."""
        out: dict[str, Any] = {"schema": PROVENANCE_SCHEMA, "version": PROVENANCE_VERSION}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (ChallengeWeights, VehicleModel)):
                value = value.as_dict()
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Any, where: str = "the plan") -> Provenance:
        """Read :meth:`to_dict`'s form; :class:`PlanningError` (one line naming the field) for anything else."""
        if not isinstance(data, Mapping):
            raise PlanningError(f"{where}: its provenance must be a JSON object, got {type(data).__name__}")
        if data.get("schema") != PROVENANCE_SCHEMA or data.get("version") != PROVENANCE_VERSION:
            raise PlanningError(f"{where}: its provenance is {data.get('schema')!r} version {data.get('version')!r}; "
                             f"this windplan reads {PROVENANCE_SCHEMA} version {PROVENANCE_VERSION}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in data]
        if missing:
            raise PlanningError(f"{where}: its provenance lacks the field {missing[0]!r}"
                             + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
        unknown = sorted(set(data) - set(names) - {"schema", "version"})
        if unknown:
            raise PlanningError(f"{where}: its provenance has fields this windplan does not know: {unknown}")
        return cls._typed({n: data[n] for n in names}, where)

    @classmethod
    def from_legacy(cls, data: Any, where: str = "the plan") -> Provenance:
        """The free ``source`` dict of a version-1 plan file; refused in one line if it holds what the record lacks."""
        if not isinstance(data, Mapping):
            raise PlanningError(f"{where}: its source must be a JSON object, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in data.items() if k not in _LEGACY_IGNORED}
        if "plan" in values and "source" not in values:  # the flight study's label
            values["source"] = values.pop("plan")
        unknown = sorted(set(values) - names)
        if unknown:
            raise PlanningError(f"{where} (plan format version 1) records {unknown} in its source, which a provenance "
                             f"record has no field for: re-plan it with plan.py")
        return cls._typed(values, where)

    @classmethod
    def _typed(cls, values: dict[str, Any], where: str) -> Provenance:
        try:
            if values.get("informed_weights") is not None:
                values["informed_weights"] = ChallengeWeights(**values["informed_weights"])
            if values.get("vehicle") is not None:
                values["vehicle"] = VehicleModel.from_dict(values["vehicle"])
            for name in ("tile_centre_xy", "tile_centre_lonlat"):
                if values.get(name) is not None:
                    x, y = values[name]
                    values[name] = (float(x), float(y))
            for name in ("speed", "wind_from_deg", "wind_compensation"):
                if values.get(name) is not None:
                    values[name] = float(values[name])
        except (TypeError, ValueError) as exc:
            raise PlanningError(f"{where}: its provenance is corrupt: {exc}") from None
        return cls(**values)
