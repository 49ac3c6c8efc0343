"""The true plant: parameter errors, friction, disturbances, torque limits, events.

Scenario kinds are registered here, one line each (:mod:`afcontrol.kinds`).
"""

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file
from afcontrol.plant.disturbance import (DISTURBANCES, BandLimitedNoise, Constant, Disturbance, PaperDisturbance,
                                         Scaled, Sinusoidal, Step, Sum, Zero)
from afcontrol.plant.export import export_plant_urdf, plant_urdf
from afcontrol.plant.friction import FRICTIONS, Friction, UrdfFriction
from afcontrol.plant.parameters import ERRORS, Payload, RandomError, ScaleError, check_physical
from afcontrol.plant.plant import Plant

ERRORS.add(ScaleError)
ERRORS.add(RandomError)
FRICTIONS.add(Friction)
FRICTIONS.add(UrdfFriction)
DISTURBANCES.add(PaperDisturbance)
DISTURBANCES.add(Sinusoidal)
DISTURBANCES.add(Constant)
DISTURBANCES.add(Step)
DISTURBANCES.add(BandLimitedNoise)

__all__ = ["DISTURBANCES", "ERRORS", "FRICTIONS", "BandLimitedNoise", "Constant", "Disturbance", "Friction",
           "PaperDisturbance", "Payload", "Plant", "RandomError", "ScaleError", "Scaled", "Sinusoidal", "Step", "Sum",
           "UrdfFriction", "Zero", "check_physical", "export_plant_urdf", "plant_urdf"]
