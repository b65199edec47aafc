"""aara: the articulated abstraction-reaction accumulator (AARA) on a simulated iCub.

The model Θ of Larcombe, Morse & Cangelosi (2011), its embodiment, perception, tutor and
protocol. The model's equations are in :mod:`aara.model.equations`.
"""

from aara.model import AARA, Params

__all__ = ["AARA", "Params", "__version__"]
__version__ = "0.1.0"
