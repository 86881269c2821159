"""Cheap tests that rule finger assignments out before any numeric work.

Three tests, cheapest first; each says why it refused (:class:`Refusal`):

1. **Reach** (exact bound): a finger's contact point stays within ``reach`` of its *anchor*, the
   origin of the first moving joint on its path (a fixed point of the base frame). ``reach`` is
   the sum of the lengths of the constant offsets below the anchor plus the prismatic strokes.
2. **Finger workspace**: the distance between two fingers' contact points lies in
   ``[d_min, d_max]``, sampled once per robot over the joint box (uniform values, limits and
   corners), widened by :data:`DISTANCE_MARGIN`.
3. **Friction against the pad normals**: for a finger with a pad normal, the angle between its
   pressing direction and the line to another finger's contact lies in a sampled
   ``[a_min, a_max]``; a contact can only be held if the angle between its inward normal and that
   line is within ``[a_min - atan(mu), a_max + atan(mu)]`` (the triangle inequality on the
   sphere). Likewise the angle between two fingers' pressing directions lies in a sampled
   ``[b_min, b_max]``, and their contacts' inward normals must make an angle within
   ``[b_min - 2 atan(mu), b_max + 2 atan(mu)]``. Sampled angles are widened by
   :data:`ANGLE_MARGIN` unless constant (a parallel gripper's pads always face each other: the
   antipodal friction test).

Sampled bounds are widened so that they are conservative in practice; a refused assignment is
one the numeric search could not have completed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from grasp_ik_ros.robots.urdf.kinematics import KinematicModel

#: (relative, absolute in m) widening of the sampled distance bounds.
DISTANCE_MARGIN = (0.05, 0.003)
#: Widening (rad) of the sampled angle bounds (none when the sampled angle is constant).
ANGLE_MARGIN = 0.1
#: Configurations sampled for the bounds.
SAMPLES = 4096


@dataclass(frozen=True)
class Refusal:
    """Why an assignment was ruled out.

    Attributes:
        test: ``'reach'``, ``'workspace'`` or ``'friction'``.
        message: a sentence naming the fingers and contacts.
    """

    test: str
    message: str


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between unit vectors (..., 3)."""
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


def _widened(angles: np.ndarray) -> tuple[float, float]:
    """The sampled range of angles, widened by :data:`ANGLE_MARGIN` (by 1e-6 when constant), within [0, pi]."""
    lo, hi = float(angles.min()), float(angles.max())
    margin = 1e-6 if hi - lo < 1e-9 else ANGLE_MARGIN
    return max(lo - margin, 0.0), min(hi + margin, math.pi)


class AssignmentBounds:
    """The bounds of the three tests for one robot (computed once; see the module docstring).

    Args:
        model: the robot's kinematics.
        finger_names: finger names, for messages.
        seed: seed of the sampling.
    """

    def __init__(self, model: KinematicModel, finger_names: tuple[str, ...], seed: int = 0):
        self.names = finger_names
        n = model.n_contacts
        nf = len(model.frame_names)
        anchors = np.zeros((n, 3))
        reach = np.zeros(n)
        stroke = np.maximum(np.abs(model.frame_gain * model.lower[model.frame_leader] + model.frame_offset),
                            np.abs(model.frame_gain * model.upper[model.frame_leader] + model.frame_offset))
        for k in range(n):
            frames = [f for f in range(nf) if model.ancestors[k, f]]
            tip = float(np.linalg.norm(model.tip_offsets[k]))
            if not frames:
                anchors[k] = model.points(np.zeros((1, len(model.joints))))[0, k]
                continue
            anchors[k] = model.frame_translations[frames[0]]
            below = sum(float(np.linalg.norm(model.frame_translations[f])) for f in frames[1:])
            slides = sum(float(stroke[f]) for f in frames if not model.frame_revolute[f])
            reach[k] = below + slides + tip
        self.anchors, self.reach = anchors, reach
        rng = np.random.default_rng(seed)
        lo, hi = model.lower, model.upper
        pick = rng.random((SAMPLES, len(lo)))
        q = np.where(pick < 0.25, lo, np.where(pick < 0.5, hi, lo + rng.random((SAMPLES, len(lo))) * (hi - lo)))
        q = np.vstack([q, lo, hi])
        ev = model.evaluate(q, jacobian=False)
        gap = ev.points[:, None, :, :] - ev.points[:, :, None, :]  # [b, i, k] = tip_k - tip_i
        dist = np.linalg.norm(gap, axis=-1)
        rel, absolute = DISTANCE_MARGIN
        self.d_max = dist.max(axis=0) * (1.0 + rel) + absolute
        self.d_min = np.maximum(dist.min(axis=0) * (1.0 - rel) - absolute, 0.0)
        self.padded = model.padded.copy()
        self.a_min = np.zeros((n, n))
        self.a_max = np.full((n, n), math.pi)
        self.b_min = np.zeros((n, n))
        self.b_max = np.full((n, n), math.pi)
        for i in np.nonzero(self.padded)[0]:
            for k in np.nonzero(self.padded)[0]:
                if k != i:
                    self.b_min[i, k], self.b_max[i, k] = _widened(_angle(ev.directions[:, i], ev.directions[:, k]))
        for i in np.nonzero(self.padded)[0]:
            for k in range(n):
                if k == i:
                    continue
                ok = dist[:, i, k] > 1e-6
                if not np.any(ok):
                    continue
                ang = _angle(ev.directions[ok, i], gap[ok, i, k] / dist[ok, i, k][:, None])
                self.a_min[i, k], self.a_max[i, k] = _widened(ang)

    def refuse(self, points: np.ndarray, inward: np.ndarray, assignment: tuple[int, ...],
               friction: float) -> Refusal | None:
        """The first test that rules ``assignment`` out, or None.

        Args:
            points: (n, 3) contact points.
            inward: (n, 3) inward unit normals.
            assignment: ``assignment[i]`` = contact held by finger i.
            friction: Coulomb friction coefficient.
        """
        a = list(assignment)
        p = points[a]
        names = self.names
        far = np.linalg.norm(p - self.anchors, axis=1) - self.reach
        i = int(np.argmax(far))
        if far[i] > 1e-9:
            return Refusal('reach', f'{names[i]} cannot reach contact {a[i]}: it is '
                                    f'{far[i] + self.reach[i]:.3f} m from its first joint, reach {self.reach[i]:.3f} m')
        n = len(a)
        gap = p[None, :, :] - p[:, None, :]
        dist = np.linalg.norm(gap, axis=-1)
        for i in range(n):
            for k in range(i + 1, n):
                if not self.d_min[i, k] <= dist[i, k] <= self.d_max[i, k]:
                    return Refusal('workspace', f'{names[i]} and {names[k]} hold contacts '
                                   f'{self.d_min[i, k]:.3f} to {self.d_max[i, k]:.3f} m apart; contacts {a[i]} and '
                                   f'{a[k]} are {dist[i, k]:.3f} m apart')
        cone = math.atan(friction)
        padded = np.nonzero(self.padded)[0]
        for i in padded:
            for k in padded:
                if k <= i:
                    continue
                ang = float(_angle(inward[a[i]], inward[a[k]]))
                if not self.b_min[i, k] - 2 * cone <= ang <= self.b_max[i, k] + 2 * cone:
                    return Refusal('friction', f'{names[i]} and {names[k]} press {math.degrees(self.b_min[i, k]):.0f} '
                                   f'to {math.degrees(self.b_max[i, k]):.0f} deg apart; the inward normals of contacts '
                                   f'{a[i]} and {a[k]} are {math.degrees(ang):.0f} deg apart (cones '
                                   f'{math.degrees(cone):.1f} deg)')
        for i in padded:
            for k in range(n):
                if k == i or dist[i, k] <= 1e-9:
                    continue
                ang = float(_angle(inward[a[i]], gap[i, k] / dist[i, k]))
                if not self.a_min[i, k] - cone <= ang <= self.a_max[i, k] + cone:
                    return Refusal('friction', f'{names[i]} cannot press contact {a[i]} inside its friction cone '
                                   f'({math.degrees(cone):.1f} deg) while {names[k]} holds contact {a[k]}')
        return None
