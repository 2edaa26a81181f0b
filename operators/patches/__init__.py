# SPDX-License-Identifier: GPL-3.0-or-later
"""Patch operators (thesis 5.3.1-5.3.3, Fig. 5.1): paint and select, edit,
transfer and presets, bookkeeping.

Every operator that changes data has {'REGISTER', 'UNDO'}, reports a
ContactEditError (an ERROR, a RuntimeError in scripts; a status-bar WARNING
at the end of an interactive tool), leaves the scene as it was, and runs
through EXEC with explicit properties: object names, patch indices (-1 =
the active patch), world-space points, angles in radians.  The interactive
versions collect the same properties by picking on the posed surface."""
from . import edit, manage, paint, repair, transfer

modules = (paint, edit, transfer, manage, repair)
