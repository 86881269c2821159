"""A robot from any URDF and a hand description, behind the core's robot interface.

:class:`UrdfRobot` is an immutable value (the kinematics are built once); per-query state lives in
the partial IK objects (:mod:`grasp_ik_ros.robots.urdf.partial_ik`). Rules it documents:

* **Joints**: the actuated joints that move a contact point (revolute, continuous and prismatic
  joints on the paths from the base frame to the tip links, mimic joints resolved to the joints
  they follow), in URDF document order. Continuous joints get the range [-pi, pi].
* **Hierarchy** (default, paper Fig. 1: the joints closer to the contacts are the more relevant):
  joints sorted by how many actuated joints lie between them and the nearest contact (0 for a
  finger's last joint), ties in document order: the fingers' distal joints, ..., the arm from
  the wrist to the base. A hand description's ``hierarchy`` may list only some joints: they come
  first, in its order, the rest follow by the default rule.
* **Home**: the hand description's ``home`` values, the middle of the range for the joints it
  leaves out.
* **Postures**: the sign pattern of the posture joints, ``'elbow_joint+ wrist_1_joint-'``
  (``+`` for >= 0). They are the hand description's ``posture_joints`` or, by default, the
  *elbow-like* joints: revolute arm joints (moving every contact) whose axis is parallel to the
  previous arm joint's and whose range includes both signs. Without any: the single posture
  ``'default'``.
* **Friction**: a finger with a ``pad_normal`` presses along it (``fingertips().pressing``) and
  its friction cone is checked; a finger without one has a zero pressing direction and no
  friction check (the base class's :meth:`~grasp_ik_ros.core.robot.Robot.violations` skips a zero row).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.robot import LIMIT_TOL, FingerSpec, Fingertips, JointKind, JointSpec, PartialIK, Robot
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.urdf.description import UrdfDescription, UrdfJointType, read_description
from grasp_ik_ros.robots.urdf.hand import MAX_POSTURE_JOINTS, HandDescription, load_hand
from grasp_ik_ros.robots.urdf.kinematics import ContactPoint, KinematicModel

if TYPE_CHECKING:
    from grasp_ik_ros.robots.urdf.collision import CollisionModel

_KINDS = {UrdfJointType.REVOLUTE: JointKind.REVOLUTE, UrdfJointType.CONTINUOUS: JointKind.CONTINUOUS,
          UrdfJointType.PRISMATIC: JointKind.PRISMATIC}
#: The posture of a robot without posture joints.
DEFAULT_POSTURE = 'default'


@dataclass(frozen=True)
class UrdfFinger(FingerSpec):
    """A finger: its contact point on the tip link and, optionally, the direction it presses.

    Attributes:
        name: finger name.
        tip_link: the link that carries the contact point.
        contact_offset: (3,) the contact point in ``tip_link``'s frame (m).
        pad_normal: (3,) unit pressing direction in ``tip_link``'s frame, or None.
    """

    contact_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pad_normal: tuple[float, float, float] | None = None


def _hand_error(hand: HandDescription, where: str, message: str) -> RobotDescriptionError:
    return hand.error(where, message)


@dataclass(frozen=True)
class UrdfRobot(Robot):
    """A spatial robot from a URDF and a hand description (see the module docstring).

    Build it with :meth:`from_files` or :meth:`from_description`. Arrays follow
    :attr:`joint_names` order.
    """

    name: str
    joints: tuple[JointSpec, ...]
    fingers: tuple[UrdfFinger, ...]
    hierarchy: tuple[str, ...]
    base_frame: str
    source: str
    kinematics: KinematicModel = field(compare=False, repr=False)
    home_values: tuple[float, ...] = ()
    friction: float = DEFAULT_FRICTION
    posture_joints: tuple[str, ...] = ()
    postures: tuple[str, ...] = (DEFAULT_POSTURE,)
    _iks: dict = field(default_factory=dict, compare=False, repr=False)
    #: the links' collision geometry (:mod:`~grasp_ik_ros.robots.urdf.collision`), None: no collision check
    collision: CollisionModel | None = field(default=None, compare=False, repr=False)

    spatial = True

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_files(cls, urdf: str | Path, hand: str | Path | HandDescription, package_dirs: Sequence[str | Path] = (),
                   srdf: str | Path | None = None, collision: bool = True) -> UrdfRobot:
        """A robot from a URDF (a path or the XML text) and a hand description (a YAML path or a loaded one).

        Args:
            urdf: the URDF file or its XML.
            hand: the hand description.
            package_dirs: folders holding the packages of the meshes' ``package://`` URIs (searched
                before ``AMENT_PREFIX_PATH`` and ``ROS_PACKAGE_PATH``).
            srdf: an SRDF (path or XML) whose ``<disable_collisions>`` pairs are not checked.
            collision: False: no collision geometry is read (no collision check).

        Raises:
            RobotDescriptionError: for an invalid URDF, hand description, SRDF, or a mismatch between them.
        """
        description = read_description(urdf)
        robot = cls.from_description(description, hand if isinstance(hand, HandDescription) else load_hand(hand))
        if not collision:
            return robot
        from grasp_ik_ros.robots.urdf.collision import CollisionModel, read_urdf_text

        text, folder = read_urdf_text(urdf)
        model = CollisionModel.from_urdf(text, description, robot.kinematics, [f.tip_link for f in robot.fingers],
                                         folder, package_dirs, srdf)
        return replace(robot, collision=model, _iks={})

    @classmethod
    def from_description(cls, description: UrdfDescription, hand: HandDescription) -> UrdfRobot:
        """A robot from a parsed URDF and a validated hand description.

        Raises:
            RobotDescriptionError: naming the hand description's field when it names a link or a
                joint the URDF does not have (or a mimic joint), a home value outside its limits,
                and the URDF's element for an unsupported joint between the base and a tip.
        """
        if hand.base_frame not in description.links:
            raise _hand_error(hand, 'base_frame', f'{hand.base_frame!r} is not a link of {description.source}')
        for i, f in enumerate(hand.fingers):
            if f.tip_link not in description.links:
                raise _hand_error(hand, f'fingers[{i}].tip_link',
                                  f'{f.tip_link!r} is not a link of {description.source}')
            try:
                description.path(hand.base_frame, f.tip_link)
            except RobotDescriptionError as exc:
                raise _hand_error(hand, f'fingers[{i}].tip_link', str(exc)) from None
        contacts = [ContactPoint(f.tip_link, f.contact_offset, f.pad_normal) for f in hand.fingers]
        kinematics = KinematicModel(description, hand.base_frame, contacts)
        joints = tuple(JointSpec(j.name, _KINDS[j.type], j.lower, j.upper) for j in kinematics.joints)
        names = [j.name for j in joints]
        by_name = description.joint_by_name

        def check_names(values: Sequence[str], where: str) -> None:
            for i, name in enumerate(values):
                if name in names:
                    continue
                joint = by_name.get(name)
                if joint is not None and joint.mimic is not None:
                    hint = f'it is a <mimic> of {joint.mimic.joint!r}: name that joint'
                elif joint is not None:
                    hint = f'it is a {joint.type.value} joint that moves no contact point'
                else:
                    hint = f'it is not a joint of {description.source}'
                raise _hand_error(hand, f'{where}[{i}]', f'{name!r}: {hint}; the actuated joints are {names}')

        check_names(hand.hierarchy, 'hierarchy')
        check_names(hand.posture_joints, 'posture_joints')
        check_names(list(hand.home), 'home')
        home = []
        for j in joints:
            value = hand.home.get(j.name, 0.5 * (j.lower + j.upper))
            if not j.lower - LIMIT_TOL <= value <= j.upper + LIMIT_TOL:
                raise _hand_error(hand, f'home.{j.name}', f'{value:g} is outside the limits [{j.lower:g}, {j.upper:g}]')
            home.append(float(value))
        default = default_hierarchy(kinematics)
        hierarchy = tuple(hand.hierarchy) + tuple(n for n in default if n not in hand.hierarchy)
        # the default: the arm's elbow-like joints, at most MAX_POSTURE_JOINTS of them (2^k classes; a long
        # chain of parallel joints would otherwise give millions)
        posture_joints = tuple(hand.posture_joints) or elbow_like_joints(kinematics)[:MAX_POSTURE_JOINTS]
        postures = posture_names(posture_joints)
        fingers = tuple(UrdfFinger(f.name, f.tip_link, f.contact_offset, f.pad_normal) for f in hand.fingers)
        return cls(description.name, joints, fingers, hierarchy, hand.base_frame,
                   f'{description.source} + {hand.source}', kinematics, tuple(home), hand.friction, posture_joints,
                   postures)

    def with_hierarchy(self, hierarchy: Sequence[str]) -> UrdfRobot:
        """The same robot with another joint hierarchy (every actuated joint exactly once)."""
        given = list(hierarchy)
        if sorted(given) != sorted(self.joint_names):
            raise RobotDescriptionError(
                f'hierarchy {given} must list every actuated joint exactly once; '
                f'the joints are {list(self.joint_names)}')
        return replace(self, hierarchy=tuple(given), _iks={})

    def without_collision(self) -> UrdfRobot:
        """The same robot without its collision geometry (the check of fingertips, limits and cones only)."""
        return replace(self, collision=None, _iks={})

    # ------------------------------------------------------------------ the robot interface
    @property
    def home_vector(self) -> np.ndarray:
        """(m,) the home posture."""
        return np.array(self.home_values)

    def home(self) -> np.ndarray:
        """(m,) the posture imitated at a cold start: the hand description's ``home`` (mid-range elsewhere)."""
        return self.home_vector

    @property
    def padded(self) -> np.ndarray:
        """(n,) True for the fingers with a pad normal (friction checked)."""
        return self.kinematics.padded

    def fingertips(self, q) -> Fingertips:
        """Contact points and pad directions (zero for fingers without a pad normal), base frame."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != len(self.joints):
            raise RobotDescriptionError(f'a joint vector has {len(self.joints)} values, got shape {q.shape}')
        flat = q.reshape(-1, q.shape[-1])
        ev = self.kinematics.evaluate(flat, jacobian=False)
        lead = q.shape[:-1]
        return Fingertips(ev.points.reshape(lead + ev.points.shape[1:]),
                          ev.directions.reshape(lead + ev.directions.shape[1:]))

    def fingertip_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Contact points and their analytic Jacobian (the kinematics', not the base class's differences).

        Always from the compiled kernel where it is enabled (``KinematicModel.evaluate(compiled=True)``).

        Args:
            q: (..., m) joint vectors.

        Returns:
            ``(points (..., n, 3), J (..., 3 n, m))``, rows ``(x_1, y_1, z_1, x_2, ...)``.
        """
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != len(self.joints):
            raise RobotDescriptionError(f'a joint vector has {len(self.joints)} values, got shape {q.shape}')
        ev = self.kinematics.evaluate(q.reshape(-1, q.shape[-1]), compiled=True)  # the search's refinements' hot path
        lead = q.shape[:-1]
        n = self.n_fingers
        return (ev.points.reshape(lead + (n, 3)), ev.jacobian.reshape(lead + (3 * n, len(self.joints))))

    def pressing_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Pad directions and their analytic Jacobian (a refinement that keeps the friction cones needs them).

        Args:
            q: (..., m) joint vectors.

        Returns:
            ``(pressing (..., n, 3), J (..., n, 3, m))``; zero rows for the fingers without a pad normal.
        """
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != len(self.joints):
            raise RobotDescriptionError(f'a joint vector has {len(self.joints)} values, got shape {q.shape}')
        ev = self.kinematics.evaluate(q.reshape(-1, q.shape[-1]), compiled=True)
        lead, n, m = q.shape[:-1], self.n_fingers, len(self.joints)
        return ev.directions.reshape(lead + (n, 3)), ev.direction_jacobian.reshape(lead + (n, 3, m))

    def partial_ik(self, friction: float) -> PartialIK:
        """The numeric partial IK at ``friction`` (made once per friction and kept)."""
        key = float(friction)
        ik = self._iks.get(key)
        if ik is None:
            from grasp_ik_ros.robots.urdf.partial_ik import NumericPartialIK

            self.warm_up()  # as the SCARA's partial IK: the compiled code is loaded with it, not in the first solve
            ik = self._iks[key] = NumericPartialIK(self, friction)
        return ik

    def extra_violations(self, q, contacts, assignment) -> list[str]:
        """Collisions with the object (``contacts.shape``), obstacles (``contacts.meta['obstacles']``), itself."""
        if self.collision is None:
            return []
        from grasp_ik_ros.robots.urdf import obstacles

        shapes, names = obstacles.of(contacts)
        return self.collision.violations(q, contacts.shape, shapes, self._pads(q, contacts, assignment), names)

    def check_report(self, q, contacts, assignment) -> dict:
        """``{'collision': ...}``: the answer's smallest clearance and its pair, what is not checked."""
        if self.collision is None:
            return {}
        from grasp_ik_ros.robots.urdf import obstacles

        shapes, names = obstacles.of(contacts)
        report = self.collision.check(q, contacts.shape, shapes, pads=self._pads(q, contacts, assignment), names=names)
        return {'collision': report.to_dict(self.collision.links)}

    def _pads(self, q, contacts, assignment) -> dict:
        """``{tip link: (its contact, sine of the pad's tilt from the inward normal)}`` (the pads' allowance)."""
        if contacts.shape is None:
            return {}
        pressing = self.fingertips(q).pressing
        out = {}
        for i, f in enumerate(self.fingers):
            c = int(assignment[i])
            cos = float(-pressing[i] @ contacts.normals[c]) if np.any(pressing[i]) else 1.0
            out[f.tip_link] = (contacts.points[c], math.sqrt(max(0.0, 1.0 - min(1.0, cos) ** 2)))
        return out

    def posture(self, q) -> str:
        """The sign pattern of the posture joints (see the module docstring)."""
        if not self.posture_joints:
            return DEFAULT_POSTURE
        q = np.asarray(q, dtype=float)
        return ' '.join(f'{n}{"+" if q[self.index(n)] >= 0 else "-"}' for n in self.posture_joints)

    def skeleton(self, q) -> list[tuple[str, np.ndarray]]:
        """``arm``: base origin and the joints moving every finger; then per finger its own joints and contact."""
        q = np.asarray(q, dtype=float).reshape(1, -1)
        km = self.kinematics
        _rot, pos = km.frames(q)
        points = km.points(q)[0]
        shared = np.all(km.ancestors, axis=0)
        arm = [np.zeros(3)] + [pos[0, f] for f in range(len(km.frame_names)) if shared[f]]
        parts = [('arm', np.array(arm))]
        for k, finger in enumerate(self.fingers):
            own = [pos[0, f] for f in range(len(km.frame_names)) if km.ancestors[k, f] and not shared[f]]
            parts.append((finger.name, np.array([arm[-1]] + own + [points[k]])))
        return parts

    def warm_up(self) -> None:
        """Load the compiled completion now, so that the first solve does not wait for it.

        After an install the first call compiles it (about 10 s, then cached on disk); later
        processes load it (about 0.4 s). :meth:`partial_ik` calls it, so the solver's construction loads
        it (the CLI's and a node's before their first solve; a node's before it says it is ready). No-op
        where the numpy completion is in use, or once loaded.
        """
        from grasp_ik_ros.robots.urdf import compiled
        from grasp_ik_ros.robots.urdf.completion import CompletionTargets, complete

        if not compiled.enabled() or getattr(self.kinematics, '_compiled_completion', None) is not None:
            return
        q = self.home_vector[None]
        ev = self.kinematics.evaluate(q, jacobian=False)
        complete(self.kinematics, q, np.ones(q.shape[1], dtype=bool), CompletionTargets(ev.points, ev.directions, 0.0))

    @cached_property
    def flippable_joints(self) -> tuple[str, ...]:
        """The posture joints that :meth:`flip_posture` flips geometrically (elbow-like: parallel to the previous).

        Computed once per robot (the robot is immutable; the scan of the tree asks on every level).
        """
        elbows = elbow_like_joints(self.kinematics)
        return tuple(n for n in self.posture_joints if n in elbows)

    def flip_postures(self, q, joints) -> list[np.ndarray]:
        """:meth:`flip_posture` of the same joint vectors for each of several joints (their poses computed once)."""
        shared: dict = {}
        return [self.flip_posture(q, joint, shared) for joint in joints]

    def flip_posture(self, q, joint: str, _shared: dict | None = None) -> np.ndarray:
        """Joint vectors with one posture joint in its other posture, the contacts (nearly) kept.

        For an elbow-like joint e (its axis parallel to the previous arm joint p's): the elbow
        point is reflected across the line from p's axis to the next joint w (a turn of p), e turns
        so that the link from the elbow still reaches w, and w (when its axis is parallel too)
        undoes the change of orientation: for a planar chain p, e, w that is exactly the other
        elbow posture with the same hand pose. Otherwise the joint is negated. The result is a
        start for a completion, not a solution.

        Args:
            q: (k, m) joint vectors.
            joint: a posture joint.

        Returns:
            (k, m) flipped joint vectors (within the limits).
        """
        q = np.array(q, dtype=float, ndmin=2)
        km = self.kinematics
        j = self.index(joint)
        path = [f for f in range(len(km.frame_names)) if km.ancestors[0, f]]
        here = [i for i, f in enumerate(path) if km.frame_leader[f] == j]
        out = q.copy()
        if not here or here[0] == 0:
            out[:, j] = -out[:, j]
            return np.clip(out, self.lower, self.upper)
        fe, fp = path[here[0]], path[here[0] - 1]
        fw = path[here[0] + 1] if here[0] + 1 < len(path) else None
        if _shared is not None and 'poses' in _shared:
            poses, axes = _shared['poses'], _shared['axes']
        else:
            poses = km.poses(q)
            axes = km.axes(poses[..., :3, :3])
            if _shared is not None:
                _shared['poses'], _shared['axes'] = poses, axes
        origin = poses[:, :-1, :3, 3]
        u = axes[:, fp]
        parallel = np.all(np.abs(np.sum(axes[:, fe] * u, -1)) > 1 - 1e-9)
        if not (km.frame_revolute[fp] and km.frame_revolute[fe] and parallel):
            out[:, j] = -out[:, j]
            return np.clip(out, self.lower, self.upper)
        w_point = origin[:, fw] if fw is not None else km.points(q)[:, 0]

        def flat(x):
            return x - np.sum(x * u, -1, keepdims=True) * u

        def angle(a, b):
            return np.arctan2(np.sum(u * np.cross(a, b), -1), np.sum(a * b, -1))

        a, e, w = flat(origin[:, fp]), flat(origin[:, fe]), flat(w_point)
        turn_p = -2.0 * angle(w - a, e - a)
        c, s_ = np.cos(turn_p)[:, None], np.sin(turn_p)[:, None]
        r = e - a
        e_new = a + c * r + s_ * np.cross(u, r) + (1 - c) * np.sum(u * r, -1, keepdims=True) * u
        turn_link = angle(w - e, w - e_new)
        changes = [(fp, turn_p), (fe, turn_link - turn_p)]
        if fw is not None and km.frame_revolute[fw] and np.all(np.abs(np.sum(axes[:, fw] * u, -1)) > 1 - 1e-9):
            changes.append((fw, -turn_link))
        for f, turn in changes:
            i = km.frame_leader[f]
            sign = np.sign(np.sum(axes[:, f] * u, -1))
            value = out[:, i] + sign * turn / km.frame_gain[f]
            for shift in (-2.0 * math.pi, 2.0 * math.pi):  # the same angle within the limits, when one is
                moved = value + shift
                value = np.where(((value < self.lower[i]) | (value > self.upper[i]))
                                 & (moved >= self.lower[i]) & (moved <= self.upper[i]), moved, value)
            out[:, i] = value
        return np.clip(out, self.lower, self.upper)


def default_hierarchy(kinematics: KinematicModel) -> tuple[str, ...]:
    """Joints sorted by how many actuated joints lie between them and the nearest contact (then document order)."""
    names = kinematics.joint_names
    distance = {n: math.inf for n in names}
    for k in range(kinematics.n_contacts):
        frames = [f for f in range(len(kinematics.frame_names)) if kinematics.ancestors[k, f]]
        below: list[int] = []
        for f in reversed(frames):  # from the contact up
            leader = int(kinematics.frame_leader[f])
            count = len({b for b in below if b != leader})
            distance[names[leader]] = min(distance[names[leader]], count)
            below.append(leader)
    order = sorted(range(len(names)), key=lambda i: (distance[names[i]], i))
    return tuple(names[i] for i in order)


def elbow_like_joints(kinematics: KinematicModel) -> tuple[str, ...]:
    """Revolute arm joints (moving every contact) parallel to the previous arm joint, with both signs in range."""
    shared = [f for f in range(len(kinematics.frame_names)) if np.all(kinematics.ancestors[:, f])]
    q0 = np.clip(np.zeros((1, len(kinematics.joints))), kinematics.lower, kinematics.upper)
    rot, _pos = kinematics.frames(q0)
    axes = kinematics.axes(rot)[0]
    out = []
    for prev, cur in zip(shared, shared[1:]):
        joint = kinematics.joints[int(kinematics.frame_leader[cur])]
        parallel = abs(abs(float(np.dot(axes[prev], axes[cur]))) - 1.0) < 1e-9
        if (parallel and kinematics.frame_revolute[cur] and kinematics.frame_revolute[prev]
                and joint.lower < 0.0 < joint.upper and kinematics.frame_gain[cur] != 0.0):
            out.append(joint.name)
    return tuple(dict.fromkeys(out))


def posture_names(posture_joints: Sequence[str]) -> tuple[str, ...]:
    """Every sign pattern of the posture joints, in a fixed order (``('default',)`` without any)."""
    if not posture_joints:
        return (DEFAULT_POSTURE,)
    return tuple(' '.join(f'{n}{s}' for n, s in zip(posture_joints, signs))
                 for signs in product('+-', repeat=len(posture_joints)))
