"""Challenge stage: the paper's flight-challenge metric on CFD or surrogate wind, and no-fly zones."""

from windplan.challenge.metric import (
    ChallengeTerms,
    challenge_terms,
    flight_challenge,
    minmax_normalise,
    proximity,
    velocity_gradient_magnitude,
)
from windplan.challenge.nofly import NoFlyZone, no_fly_zone
from windplan.challenge.weights import ChallengeWeights

__all__ = [
    "ChallengeTerms",
    "ChallengeWeights",
    "NoFlyZone",
    "challenge_terms",
    "flight_challenge",
    "minmax_normalise",
    "no_fly_zone",
    "proximity",
    "velocity_gradient_magnitude",
]
