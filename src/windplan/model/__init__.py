"""Model stage: the FiLM-conditioned 3D U-Net surrogate of the CFD wind.

``load_surrogate(path).predict(scene, speed, wind_from_deg)`` is all a planner needs.
Imports only :mod:`windplan.data`, :mod:`windplan.geometry` and :mod:`windplan.conventions`.
"""

from windplan.model.film_unet import PRESETS, FilmUNet, GridError, count_parameters
from windplan.model.inference import Surrogate, SurrogateError, load_surrogate

__all__ = ["PRESETS", "FilmUNet", "GridError", "Surrogate", "SurrogateError", "count_parameters", "load_surrogate"]
