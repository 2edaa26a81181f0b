# SPDX-License-Identifier: GPL-3.0-or-later
"""Hand-design prototyping (thesis 8.1): the design study operator
(``ops``) and its Blender reading (``reading``)."""
from . import ops

modules = (ops,)
