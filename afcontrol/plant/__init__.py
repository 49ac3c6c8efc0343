"""The true plant: parameter errors, friction, disturbances, torque limits, events."""

from afcontrol.plant.disturbance import (BandLimitedNoise, Constant, Disturbance, PaperDisturbance, Scaled,
                                         Sinusoidal, Step, Sum, Zero)
from afcontrol.plant.export import export_plant_urdf, plant_urdf
from afcontrol.plant.friction import Friction
from afcontrol.plant.parameters import Payload, RandomError, ScaleError, check_physical
from afcontrol.plant.plant import Plant

__all__ = ["BandLimitedNoise", "Constant", "Disturbance", "Friction", "PaperDisturbance", "Payload", "Plant",
           "RandomError", "ScaleError", "Scaled", "Sinusoidal", "Step", "Sum", "Zero", "check_physical", "export_plant_urdf", "plant_urdf"]
