# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo Preview panel and its operators (build, hold test, bake, live, export)."""

modules = ()
