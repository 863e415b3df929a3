"""windplan: wind-aware flight planning for small drones in cities.

Pipeline stages, one sub-package each, data flowing one way::

    geometry -> cfd -> data -> model -> challenge -> planning -> flight

``windplan.tasks`` is the only layer that knows about Hydra. Conventions (axis order,
units, frames) live in :mod:`windplan.conventions` and nowhere else.
"""

__version__ = "0.1.0"
