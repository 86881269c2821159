"""Why a contact set has no grasp: reach, hand span, friction cones, or the rest (for the solver's message)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from grasp_ik_ros.core.robot import all_assignments

if TYPE_CHECKING:
    from grasp_ik_ros.robots.scara.partial_ik import ContactIK


def infeasible_reason(ctx: ContactIK) -> str:
    """A sentence a person can act on, saying why no assignment of ``ctx``'s contact set is feasible.

    Tested in order: a contact beyond the fingertips' reach, contacts wider apart than the hand
    spans, every assignment ruled out by the friction pre-check; otherwise the kinematic
    constraints together.
    """
    r = ctx.robot
    contacts = ctx.contacts
    slides = list(r.layout.slides)
    l1, l2 = r.link_lengths
    slide_max = float(max(r.upper[slides]))
    reach = l1 + l2 + r.palm_offset + max(np.hypot(*f.pivot) for f in r.fingers) + slide_max
    dist = np.linalg.norm(contacts.points, axis=1)
    if dist.max() > reach:
        i = int(np.argmax(dist))
        return (f'contacts out of reach: contact {i} is {dist[i]:.3f} m from the base, the fingertips '
                f'reach at most {reach:.3f} m')
    span = float(np.max(np.linalg.norm(contacts.points[:, None] - contacts.points[None], axis=2)))
    bases = np.array([f.pivot for f in r.fingers])
    hand = float(np.max(np.linalg.norm(bases[:, None] - bases[None], axis=2))) + 2 * slide_max
    if span > hand:
        return f'contacts {span:.3f} m apart: wider than the hand can span ({hand:.3f} m)'
    aiks = ctx.assignments(all_assignments(r.n_fingers))  # already scanned by the tree: cached
    if all(a.pruned for a in aiks):
        friction = ctx.ik.friction
        return (f'no finger assignment fits the friction cones (mu = {friction:g}, half-angle '
                f'{math.degrees(math.atan(friction)):.1f} deg): check the contact normals point out '
                f'of the object')
    return ('no assignment is kinematically feasible: every finger-to-contact assignment breaks a joint '
            'limit, a finger stroke, a friction cone or collides with the object')
