"""afcontrol: model-based control of n-link robot arms.

The import graph is the architecture: model -> plant -> fuzzy/controllers ->
trajectories -> simulation -> results -> (metrics, plots, viz, cli). Importing
``afcontrol`` loads neither matplotlib nor meshcat.
"""

from afcontrol.errors import AfcontrolError
from afcontrol.model import RobotModel, load_robot

__version__ = "0.1.0"

__all__ = ["AfcontrolError", "RobotModel", "load_robot", "__version__"]
