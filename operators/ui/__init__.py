# SPDX-License-Identifier: GPL-3.0-or-later
"""User interface: sidebar panels, toolbar tools, rotate/bend disks,
viewport overlays and the keymap (the operators live beside, by feature)."""
from . import gizmos, keymap, overlay, panels, tools

modules = (panels, tools, keymap, overlay, gizmos)      # tools after their operators
