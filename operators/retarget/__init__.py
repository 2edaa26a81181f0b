# SPDX-License-Identifier: GPL-3.0-or-later
"""The Retarget panel and its operators (thesis ch. 6): import, extract
contacts, transfer, solve, refine, fit, bake, metrics, run."""

modules = ()
