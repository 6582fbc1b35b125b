"""The array type names the whole project annotates with.

Recommended import: ``from models.arrays import FloatArray``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: A float64 numpy array of any shape.
FloatArray = NDArray[np.float64]
