# SPDX-License-Identifier: GPL-3.0-or-later
"""ContactMPC (thesis ch. 7): tracking a retargeted motion in MuJoCo with
max-selection predictive sampling over the control points of PCA B-spline
curves (Eq. 7.1-7.3), the contact-correspondence cost (Eq. 7.2) and the
time-to-failure metric (§7.3).  No bpy.  See docs/contact_mpc.md.

* :mod:`.pca` -- the PCA curves and the joint-space curves (the ablation);
* :mod:`.sampling` -- the perturbed control points and the rollouts;
* :mod:`.cost` -- Eq. 7.2, vectorised over rollouts;
* :mod:`.ttf` -- time to failure;
* :mod:`.task` -- what a task hands the controller;
* :mod:`.controller` -- the receding-horizon loop and its settings.
"""
from .controller import BUDGET, THESIS, MPCSettings, TrackResult, track
from .cost import CostTerms, CostWeights, rollout_cost
from .pca import SplinePolicy, joint_curves, pca_curves
from .sampling import Planner, PlanResult, affected_control, perturb
from .task import MPCTask
from .ttf import TTF, time_to_failure

__all__ = ["BUDGET", "THESIS", "CostTerms", "CostWeights", "MPCSettings", "MPCTask", "PlanResult", "Planner",
           "SplinePolicy", "TTF", "TrackResult", "affected_control", "joint_curves", "pca_curves", "perturb",
           "rollout_cost", "time_to_failure", "track"]
