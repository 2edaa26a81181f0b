# SPDX-License-Identifier: GPL-3.0-or-later
"""numpy values in JSON reports and files: ``json.dump(x, f, default=default)``."""
import numpy as np


def default(x):
    """``json`` fallback: numpy scalars as Python numbers, arrays as lists."""
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(type(x).__name__)
