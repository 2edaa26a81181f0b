# SPDX-License-Identifier: GPL-3.0-or-later
"""Animated contacts (thesis 5.4.4): ``channels`` (a patch's keyable
channels at the current frame -> the evaluated patch; the frame-change
handler), ``remap`` (F-curves follow their patch when patches are deleted or
reordered), ``keys`` (an action's keys, put back on Esc), ``solve_range``
(the per-frame solve), ``ops`` (Solve Frame Range), ``panel``."""
from . import channels, ops, panel

modules = (channels, ops, panel)
