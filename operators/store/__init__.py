# SPDX-License-Identifier: GPL-3.0-or-later
"""Stored data: the PropertyGroups (``props``), the only writer of patches
and pairs (``patches``), and the preset library (``presets``)."""
