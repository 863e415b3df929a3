"""Flight stage: fly plans (null, simulated in the CFD wind, or on a Crazyflie) and score the flights.

Typical use::

    from windplan.flight import NullBackend
    log = NullBackend().fly(load_plan("plan_surrogate.json"), trial=0, seed=0)
    log.save("flight.npz")

    sim = SimBackend(fields, occupancy, dx, origin)   # rotorpy, the `flight` extra
    log = sim.fly(plan, trial=0, seed=1234)

    cf = CflibBackend(CflibOptions(uri="radio://0/80/2M/E7E7E7E7E7", mocap_type="optitrack",
                                   mocap_hostname="10.0.0.2", rigid_body="cf1"))  # cflib + motioncapture
    log = cf.fly(plan, trial=0, seed=0)
"""

from windplan.flight.backend import FlightBackend, NullBackend, body_rates, flat_attitude, log_clock
from windplan.flight.cflib import CflibBackend, CflibOptions, FlightInterrupted  # imports cflib only when flying
from windplan.flight.crazyswarm import load_crazyswarm_csv, save_crazyswarm_csv
from windplan.flight.errors import FlightError
from windplan.flight.geofence import Geofence
from windplan.flight.log import EVENT_KINDS, LOG_FORMAT, LOG_VERSION, FlightLog, load_flight_log
from windplan.flight.sim import SimBackend  # imports rotorpy only when a SimBackend is built
from windplan.flight.wind import CfdWind

__all__ = [
    "EVENT_KINDS",
    "LOG_FORMAT",
    "LOG_VERSION",
    "CfdWind",
    "CflibBackend",
    "CflibOptions",
    "FlightBackend",
    "FlightError",
    "FlightInterrupted",
    "FlightLog",
    "Geofence",
    "NullBackend",
    "SimBackend",
    "body_rates",
    "flat_attitude",
    "load_crazyswarm_csv",
    "load_flight_log",
    "log_clock",
    "save_crazyswarm_csv",
]
