# SPDX-License-Identifier: GPL-3.0-or-later
"""The running loss of Eq. 7.2, vectorised over rollouts and steps:

    l(x_t, u_t) = λ_o |q̂_o(t) - q_o(t)|² + λ_c |c(q_a(t)) - c(q_o(t))|² + λ_v |q̇_a|²

* object tracking: q_o the object's configuration (the doorknob: door and
  knob angles, rad) against the demonstration's q̂_o;
* contact correspondence: c(q_a), c(q_o) the world positions (m) of the
  expected hand and object contact points of that time (the pairs
  expected at that frame; stacked, so the term is the sum over the
  active pairs of the squared distances);
* hand velocity: q̇_a the agent's joint velocities (m/s, rad/s).

The cost of a rollout is ``dt * sum_t l`` over its horizon steps (s times
the loss's units), so it does not depend on the planning timestep.
"""
from dataclasses import dataclass

import numpy as np

from ....contact_edit import args


@dataclass(frozen=True)
class CostWeights:
    """λ_o (1/rad²), λ_c (1/m²), λ_v (s²/rad²), the same for every variant.
    λ_o and λ_c put a 0.1 rad object error and 1 cm on each of ~10 pairs
    at one order; λ_v is a regulariser: at 0.01 the velocity of a σ-sized
    PC perturbation (0.1-0.24 per 0.5 s horizon, measured on the doorknob
    in the twist) outweighed every object-tracking gain (< 0.25) and the
    nominal always won, so it is 10x smaller."""
    object: float = 1.0
    contact: float = 100.0
    velocity: float = 0.001

    def __post_init__(self):
        for name in ("object", "contact", "velocity"):
            args.number(f"cost weight {name}", getattr(self, name), lo=0.0)


@dataclass(frozen=True)
class CostTerms:
    """Per rollout (S,): the three weighted terms and their ``total``."""
    object: np.ndarray
    contact: np.ndarray
    velocity: np.ndarray

    @property
    def total(self):
        return self.object + self.contact + self.velocity


def rollout_cost(q_object, target, hand_points, object_points, active, hand_velocity, weights, dt):
    """Eq. 7.2 summed over the horizon.

    ``q_object`` (S, H, n_o) simulated object configuration, ``target``
    (H, n_o) demonstrated; ``hand_points`` / ``object_points`` (S, H, P, 3)
    world positions of the paired contact points, ``active`` (H, P) bool;
    ``hand_velocity`` (S, H, n_a); ``weights`` :class:`CostWeights`;
    ``dt`` the step (s).  Returns :class:`CostTerms`."""
    e = q_object - target[None]
    obj = weights.object * np.einsum("sho,sho->s", e, e)
    d = hand_points - object_points
    con = weights.contact * np.einsum("shpc,shpc,hp->s", d, d, active.astype(float))
    vel = weights.velocity * np.einsum("sha,sha->s", hand_velocity, hand_velocity)
    return CostTerms(object=obj * dt, contact=con * dt, velocity=vel * dt)
