"""The robot model: a planar SCARA arm with a multi-finger gripper, read from its URDF.

The model is a ROS-free value object built from the robot description (URDF, read by
:mod:`grasp_ik_ros.robots.scara.urdf`), which is the source of truth. It supports the family
of robots of the paper's Sec. V example:

* an arm of three revolute joints about z (``shoulder``, ``elbow``, ``wrist``) whose links lie
  along their frames' x axes, ending in a fixed palm frame (x = approach, y = left);
* a hand of n prismatic fingers; each finger either has a fixed closing direction or is turned
  by the single abduction joint (directly, or through a ``<mimic>`` joint with a multiplier).

Conventions (REP 103): metres, radians, z up; everything lies in the x-y plane of
``base_link``. A joint vector ``q`` always lists the actuated joints in
:attr:`RobotModel.joint_names` order: the arm joints from the base, the abduction joint, then
the finger slides in finger order (:attr:`RobotModel.layout` gives their positions). Mimic
joints are never part of ``q``.

Posture: ``elbow up`` means the elbow joint is negative, i.e. the elbow point lies to the left
of the line from the shoulder to the wrist (seen from above, z toward the viewer);
``elbow down`` means elbow >= 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from grasp_ik_ros.core.robot import FingerSpec, Fingertips, JointKind, JointSpec, PartialIK, Robot
from grasp_ik_ros.errors import RobotDescriptionError
from grasp_ik_ros.robots.scara.closed_form import compiled_kernel
from grasp_ik_ros.robots.scara.feasibility import PolygonEdges, collisions
from grasp_ik_ros.robots.scara.urdf import PLANAR_TOL, UrdfJoint, parse_urdf, read_urdf


@dataclass(frozen=True)
class Finger(FingerSpec):
    """A prismatic finger of the hand, in the palm frame.

    At abduction ``a`` the finger's base is ``pivot + R(gain * a) @ offset`` and its closing
    direction has angle ``angle0 + gain * a``; the fingertip is ``base + slide * direction``.

    Attributes:
        name: finger name (``finger_1`` ...).
        slide_joint: name of its prismatic joint.
        tip_link: name of the fingertip link.
        pivot: (2,) point the finger turns about (its base when it does not turn).
        offset: (2,) base minus pivot at abduction 0.
        angle0: closing-direction angle at abduction 0 (rad, palm frame).
        abduction_gain: d(angle)/d(abduction): 0 for a fixed finger, +1, -1 or a mimic multiplier.
    """

    slide_joint: str
    pivot: tuple[float, float]
    offset: tuple[float, float]
    angle0: float
    abduction_gain: float


@dataclass(frozen=True)
class JointLayout:
    """Where the parts of the robot sit in a joint vector ``q``.

    Attributes:
        arm: positions of (shoulder, elbow, wrist).
        abduction: position of the abduction joint.
        slides: positions of the finger slides, in finger order.
        wraps: (m,) True for the joints whose values are angles on the circle (the arm's: the
            arm IK gives them wrapped to [-pi, pi), and values are compared modulo a turn).
    """

    arm: tuple[int, int, int]
    abduction: int
    slides: tuple[int, ...]
    wraps: tuple[bool, ...]


@dataclass(frozen=True)
class Kinematics:
    """Forward kinematics of one or many configurations (leading dimensions ``...``).

    Attributes:
        tips: (..., n, 2) fingertip positions, base frame.
        bases: (..., n, 2) finger base points, base frame.
        directions: (..., n, 2) unit closing directions, base frame.
        palm: (..., 3) palm frame pose (x, y, phi).
        wrist_point: (..., 2) position of the wrist joint.
        elbow_point: (..., 2) position of the elbow joint.
    """

    tips: np.ndarray
    bases: np.ndarray
    directions: np.ndarray
    palm: np.ndarray
    wrist_point: np.ndarray
    elbow_point: np.ndarray


@dataclass(frozen=True)
class ArmIK:
    """Arm inverse kinematics for palm poses; last axis = (elbow up, elbow down).

    Attributes:
        shoulder: (..., 2) shoulder angles.
        elbow: (..., 2) elbow angles (index 0: elbow up, < 0; index 1: elbow down, >= 0).
        wrist: (..., 2) wrist angles wrapped to [-pi, pi].
        reachable: (..., 2) True where the wrist point is within reach (limits not checked).
    """

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    reachable: np.ndarray


def wrap_angle(x):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(x) + np.pi) % (2.0 * np.pi) - np.pi


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _arm(children: dict[str, list[UrdfJoint]], base: str,
         source: str) -> tuple[list[UrdfJoint], str, float, float, float]:
    """The arm: the single chain from the base link to the link with several children (the palm).

    Returns:
        (its three revolute joints, the palm link, l1, l2, palm offset).
    """
    arm: list[UrdfJoint] = []
    link = base
    while len(children.get(link, [])) == 1:
        j = children[link][0]
        if j.kind == 'prismatic':
            break
        arm.append(j)
        link = j.child
    palm = link
    revs = [j for j in arm if j.kind == 'revolute']
    if len(revs) != 3:
        raise RobotDescriptionError(
            f'{source}: the arm from base_link to the palm must have 3 revolute joints, found '
            f'{[j.name for j in revs]}'
        )
    for j in arm:
        if abs(j.xyz[1]) > PLANAR_TOL or abs(j.rpy[2]) > PLANAR_TOL:
            raise RobotDescriptionError(
                f'{source}: arm joint {j.name!r} must be offset along its parent x axis with no yaw'
            )
        if j.kind == 'revolute' and (abs(j.axis[0]) > PLANAR_TOL or abs(j.axis[1]) > PLANAR_TOL
                                     or j.axis[2] <= 0):
            raise RobotDescriptionError(f'{source}: arm joint {j.name!r} must turn about +z')
        if j.mimic is not None:
            raise RobotDescriptionError(f'{source}: arm joint {j.name!r} is a <mimic> joint; the arm joints '
                                        'must be independent')
    # link lengths: offsets between revolute joints, then wrist to palm.
    offsets = [j.xyz[0] for j in arm]
    rev_idx = [i for i, j in enumerate(arm) if j.kind == 'revolute']
    if any(abs(offsets[i]) > PLANAR_TOL for i in range(rev_idx[0] + 1)):
        raise RobotDescriptionError(f'{source}: the shoulder must sit at the base_link origin')
    l1 = sum(offsets[rev_idx[0] + 1: rev_idx[1] + 1])
    l2 = sum(offsets[rev_idx[1] + 1: rev_idx[2] + 1])
    lp = sum(offsets[rev_idx[2] + 1:])
    return revs, palm, l1, l2, lp


def _finger(tip: str, palm: str, by_child: dict[str, UrdfJoint], abduction: str | None,
            source: str) -> tuple[Finger, JointSpec, str | None]:
    """One finger from the joints between the palm and its tip link.

    Args:
        tip: the fingertip link.
        palm: the palm link.
        by_child: URDF joints by child link.
        abduction: the joint turning the fingers read so far (None: none yet).
        source: where the URDF comes from (for messages).

    Returns:
        (the finger, its slide joint, the joint turning the fingers: ``abduction`` or this finger's).
    """
    chain: list[UrdfJoint] = []
    lk = tip
    while lk != palm:
        if lk not in by_child:
            raise RobotDescriptionError(f'{source}: fingertip {tip!r} is not below the palm {palm!r}')
        j = by_child[lk]
        chain.append(j)
        lk = j.parent
    chain.reverse()
    prism = [j for j in chain if j.kind == 'prismatic']
    if len(prism) != 1 or chain[-1] is not prism[0]:
        raise RobotDescriptionError(
            f'{source}: finger {tip!r} must end in exactly one prismatic joint whose child is the tip'
        )
    rot_joints = [j for j in chain if j.kind == 'revolute']
    if len(rot_joints) > 1:
        raise RobotDescriptionError(f'{source}: finger {tip!r} has more than one revolute joint')
    gain, extra = 0.0, 0.0
    if rot_joints:
        rj = rot_joints[0]
        sign = 1.0 if rj.axis[2] > 0 else -1.0
        if abs(rj.axis[0]) > PLANAR_TOL or abs(rj.axis[1]) > PLANAR_TOL or abs(rj.axis[2]) < 1e-12:
            raise RobotDescriptionError(f'{source}: joint {rj.name!r} must turn about z')
        if rj.mimic is None:
            driver, mult, off = rj.name, 1.0, 0.0
        else:
            driver, mult, off = rj.mimic
        if abduction is None:
            abduction = driver
        elif driver != abduction:
            raise RobotDescriptionError(
                f'{source}: fingers are turned by {abduction!r} and {driver!r}; one abduction joint only'
            )
        gain, extra = sign * mult, sign * off
    # Walk the chain in the palm frame at abduction 0.
    pos = np.zeros(2)
    yaw = 0.0
    pivot = None
    for j in chain:
        pos = pos + _rot(yaw) @ np.array(j.xyz[:2])
        yaw += j.rpy[2]
        if j.kind == 'revolute':
            pivot = pos.copy()
            yaw += extra
    slide = prism[0]
    ax = np.array(slide.axis[:2])
    if abs(slide.axis[2]) > PLANAR_TOL or np.linalg.norm(ax) < 1e-12:
        raise RobotDescriptionError(f'{source}: slide {slide.name!r} must move in the x-y plane')
    angle0 = yaw + math.atan2(ax[1], ax[0])
    if pivot is None:
        pivot, offset = pos, np.zeros(2)
    else:
        offset = pos - pivot
    finger = Finger(tip[: -len('_tip')], tip, slide.name, (float(pivot[0]), float(pivot[1])),
                    (float(offset[0]), float(offset[1])), float(wrap_angle(angle0)), float(gain))
    return finger, JointSpec(slide.name, JointKind.PRISMATIC, slide.lower, slide.upper), abduction


@dataclass(frozen=True)
class RobotModel(Robot):
    """A planar SCARA arm with an n-finger gripper (see the module docstring).

    Build it with :meth:`from_urdf`. All arrays follow :attr:`joint_names` order.
    """

    name: str
    joints: tuple[JointSpec, ...]
    fingers: tuple[Finger, ...]
    link_lengths: tuple[float, float]
    palm_offset: float
    palm_half_width: float
    abduction_joint: str
    hierarchy: tuple[str, ...]
    base_frame: str = 'base_link'
    palm_link: str = 'palm'
    source: str = ''
    _index: dict = field(default_factory=dict, compare=False, repr=False)
    _iks: dict = field(default_factory=dict, compare=False, repr=False)
    #: The last single configuration's kinematics and the last contour's edges (a check of one answer asks twice).
    _memo: dict = field(default_factory=dict, compare=False, repr=False)
    #: Where the arm joints, the abduction and the finger slides sit in ``q`` (set at construction).
    layout: JointLayout = field(init=False, compare=False, repr=False)

    #: Elbow up (elbow joint < 0) and elbow down.
    postures = ('elbow_up', 'elbow_down')

    def __post_init__(self):
        """Index joints, find the joint layout and validate the hierarchy."""
        self._index.clear()
        self._index.update({j.name: i for i, j in enumerate(self.joints)})
        names = list(self.joint_names)
        given = list(self.hierarchy)
        if any(not isinstance(h, str) for h in given) or sorted(given) != sorted(names):
            missing = [n for n in names if n not in given]
            unknown = [h for h in given if h not in names]
            dup = sorted({h for h in given if isinstance(h, str) and given.count(h) > 1})
            detail = '; '.join(f'{k} {v}' for k, v in (('missing', missing), ('unknown', unknown),
                                                        ('repeated', dup)) if v)
            raise RobotDescriptionError(
                f'hierarchy {given} must list every actuated joint exactly once ({detail}); the joints are {names}'
            )
        slides = tuple(self.index(f.slide_joint) for f in self.fingers)
        abduction = self.index(self.abduction_joint)
        arm = tuple(i for i in range(len(self.joints)) if i != abduction and i not in slides)
        if len(arm) != 3:
            raise RobotDescriptionError(f'the arm needs 3 joints besides the abduction and the finger slides, got '
                                        f'{[names[i] for i in arm]}')
        object.__setattr__(self, 'layout', JointLayout(arm, abduction, slides,
                                                       tuple(i in arm for i in range(len(self.joints)))))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path: str | Path | None = None, hierarchy=None, palm_half_width: float = 0.07,
                  text: str | None = None) -> RobotModel:
        """Read the model from a URDF file (default: the shipped ``urdf/scara_gripper.urdf``).

        Args:
            path: URDF file; None for the package's robot description.
            hierarchy: joint names in relevance order; None for the default (abduction, the
                turning fingers' slides, the fixed fingers' slides, then the arm from the wrist).
            palm_half_width: half the palm plate's length along palm y (m).
            text: URDF text instead of a file (``path`` is then only used in messages).

        Raises:
            RobotDescriptionError: when the file is missing or describes another kind of robot.
        """
        if text is None:
            text, source = read_urdf(path)
        else:
            source = str(path) if path is not None else '<urdf text>'
        name, joints, links = parse_urdf(text, source)
        by_child = {j.child: j for j in joints.values()}
        children: dict[str, list[UrdfJoint]] = {}
        for j in joints.values():
            children.setdefault(j.parent, []).append(j)
        base = 'base_link'
        if base not in links:
            raise RobotDescriptionError(f'{source}: no base_link')
        revs, palm, l1, l2, lp = _arm(children, base, source)

        # Hand: every link ending in _tip below the palm.
        tips = sorted(lk for lk in links if lk.endswith('_tip'))
        if not tips:
            raise RobotDescriptionError(f'{source}: no fingertip links (<finger>_tip)')
        fingers: list[Finger] = []
        abduction: str | None = None
        slides: list[JointSpec] = []
        for tip in tips:
            finger, slide, abduction = _finger(tip, palm, by_child, abduction, source)
            fingers.append(finger)
            slides.append(slide)
        if abduction is None:
            raise RobotDescriptionError(f'{source}: no abduction joint turns any finger')
        aj = joints.get(abduction)
        if aj is None or aj.kind != 'revolute' or aj.mimic is not None:
            raise RobotDescriptionError(
                f'{source}: the fingers are turned by {abduction!r}, which must be an actuated revolute joint '
                'of the URDF (a <mimic> must name one)'
            )
        arm_joints = [JointSpec(j.name, JointKind.REVOLUTE, j.lower, j.upper) for j in revs]
        all_joints = tuple(arm_joints + [JointSpec(aj.name, JointKind.REVOLUTE, aj.lower, aj.upper)] + slides)
        if hierarchy is None:
            turning = [f.slide_joint for f in fingers if f.abduction_gain != 0.0]
            fixed = [f.slide_joint for f in fingers if f.abduction_gain == 0.0]
            hierarchy = [abduction] + turning + fixed + [j.name for j in reversed(arm_joints)]
        return cls(name, all_joints, tuple(fingers), (float(l1), float(l2)), float(lp), float(palm_half_width),
                   abduction, tuple(hierarchy), base, palm, source)

    def with_hierarchy(self, hierarchy) -> RobotModel:
        """The same robot with another joint hierarchy (relevance order)."""
        return replace(self, hierarchy=tuple(hierarchy), _index={}, _iks={}, _memo={})

    # ------------------------------------------------------------------ accessors
    @property
    def arm_joint_names(self) -> tuple[str, str, str]:
        """(shoulder, elbow, wrist) joint names."""
        return tuple(self.joints[i].name for i in self.layout.arm)

    def index(self, joint: str) -> int:
        """Position of a joint in the joint vector."""
        try:
            return self._index[joint]
        except KeyError:
            raise RobotDescriptionError(
                f'unknown joint {joint!r}; the robot has {list(self.joint_names)}'
            ) from None

    # ------------------------------------------------------------------ the robot interface
    def fingertips(self, q) -> Fingertips:
        """Fingertip points and closing directions (the pressing directions), base frame."""
        k = self.fk(q)
        return Fingertips(k.tips, k.directions)

    def partial_ik(self, friction: float) -> PartialIK:
        """The closed-form partial IK at ``friction`` (made once per friction and kept)."""
        key = float(friction)
        ik = self._iks.get(key)
        if ik is None:
            from grasp_ik_ros.robots.scara.partial_ik import PlanarHandIK  # it imports this module

            ik = self._iks[key] = PlanarHandIK(self, friction=friction)
        return ik

    def posture(self, q) -> str:
        """``'elbow_up'`` when the elbow joint is negative, else ``'elbow_down'``."""
        return self.postures[0] if float(np.asarray(q, dtype=float)[self.layout.arm[1]]) < 0 else self.postures[1]

    def postures_of(self, qs) -> list[str]:
        """:meth:`posture` of each row of ``qs`` (N, m), from one comparison of the elbow column."""
        up, down = self.postures[0], self.postures[1]
        return [up if neg else down for neg in (np.asarray(qs, dtype=float)[:, self.layout.arm[1]] < 0).tolist()]

    def fingertip_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips and their analytic Jacobian (:func:`~grasp_ik_ros.robots.scara.jacobian.fingertip_jacobian`)."""
        from grasp_ik_ros.robots.scara.jacobian import fingertip_jacobian

        return fingertip_jacobian(self, q)

    def skeleton(self, q) -> list[tuple[str, np.ndarray]]:
        """``arm`` (base, elbow, wrist, palm centre), ``palm`` (the plate) and one segment per finger."""
        k = self.fk(np.asarray(q, dtype=float))
        x, y, phi = (float(v) for v in k.palm)
        side = np.array([-math.sin(phi), math.cos(phi)]) * self.palm_half_width
        centre = np.array([x, y])
        parts = [('arm', np.array([[0.0, 0.0], k.elbow_point, k.wrist_point, centre])),
                 ('palm', np.array([centre - side, centre + side]))]
        parts += [(f.name, np.array([k.bases[i], k.tips[i]])) for i, f in enumerate(self.fingers)]
        return parts

    def extra_violations(self, q, contacts, assignment) -> list[str]:
        """A finger body or the palm plate through the object's contour, when it is known."""
        if contacts.contour is None:
            return []
        k = self.fk(q)
        poly = self.polygon_edges(contacts.contour)
        fast = compiled_kernel(None, 'pose_collides')  # the same test compiled (robots/scara/compiled.py)
        if fast is not None:
            hit = fast(self.palm_half_width, k.bases, k.tips, k.directions, k.palm, poly)
        else:
            hit = bool(collisions(self.palm_half_width, k.bases[None], k.tips[None], k.directions[None], k.palm[None],
                                  poly)[0])
        return ['a finger or the palm passes through the object'] if hit else []

    def polygon_edges(self, contour: np.ndarray) -> PolygonEdges:
        """The collision tests' edges of a contour; the last contour's are kept (the scan and the check share them)."""
        last = self._memo.get('polygon')
        key = contour.tobytes() if type(contour) is np.ndarray else None  # (its values: a cheaper test than theirs)
        if last is not None and last[0] is contour and (
                last[2] == key if key is not None else np.array_equal(last[1].e0, contour)):
            return last[1]
        last = self._memo['polygon'] = (contour, PolygonEdges(contour), key)
        return last[1]

    # ------------------------------------------------------------------ hand geometry
    def finger_lines(self, abduction):
        """Finger bases and closing directions in the palm frame.

        Args:
            abduction: array (...,) of abduction values.

        Returns:
            (bases (..., n, 2), directions (..., n, 2)).
        """
        a = np.asarray(abduction, dtype=float)[..., None]
        gains = np.array([f.abduction_gain for f in self.fingers])
        ang = np.array([f.angle0 for f in self.fingers]) + gains * a
        rot = gains * a
        off = np.array([f.offset for f in self.fingers])
        piv = np.array([f.pivot for f in self.fingers])
        c, s = np.cos(rot), np.sin(rot)
        bx = piv[:, 0] + c * off[:, 0] - s * off[:, 1]
        by = piv[:, 1] + s * off[:, 0] + c * off[:, 1]
        bases = np.stack([bx, by], axis=-1)
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        return bases, dirs

    # ------------------------------------------------------------------ kinematics
    def fk(self, q) -> Kinematics:
        """Forward kinematics, vectorized over leading dimensions of ``q`` (..., m)."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != len(self.joints):
            raise RobotDescriptionError(f'a joint vector has {len(self.joints)} values, got shape {q.shape}')
        if q.ndim == 1:
            key = q.tobytes()
            last = self._memo.get('fk')
            if last is not None and last[0] == key:
                return last[1]
            out = self._fk_one(q)
            for v in vars(out).values():
                v.flags.writeable = False  # shared by the callers that ask again
            self._memo['fk'] = (key, out)
            return out
        return self._fk(q)

    def _fk_one(self, q: np.ndarray) -> Kinematics:
        """:meth:`_fk` of one joint vector in plain floats, the same operations in the same order.

        numpy's per-call cost is most of a single configuration's time; ``test_kinematics`` pins
        the agreement.
        """
        cos, sin = math.cos, math.sin
        l1, l2 = self.link_lengths
        arm = self.layout.arm
        qs = q.tolist()
        sh, el, wr = qs[arm[0]], qs[arm[1]], qs[arm[2]]
        a = qs[self.layout.abduction]
        ex, ey = l1 * cos(sh), l1 * sin(sh)
        se = sh + el
        wx, wy = ex + l2 * cos(se), ey + l2 * sin(se)
        phi = se + wr
        cph, sph = cos(phi), sin(phi)
        px, py = wx + self.palm_offset * cph, wy + self.palm_offset * sph
        tips, bases, dirs = [], [], []
        for f, i_slide in zip(self.fingers, self.layout.slides):
            gain = f.abduction_gain
            ang = f.angle0 + gain * a
            rot = gain * a
            c, s_ = cos(rot), sin(rot)
            bx = f.pivot[0] + c * f.offset[0] - s_ * f.offset[1]
            by = f.pivot[1] + s_ * f.offset[0] + c * f.offset[1]
            dx, dy = cos(ang), sin(ang)
            tx, ty = bx + qs[i_slide] * dx, by + qs[i_slide] * dy
            tips.append((cph * tx - sph * ty + px, sph * tx + cph * ty + py))
            bases.append((cph * bx - sph * by + px, sph * bx + cph * by + py))
            dirs.append((cph * dx - sph * dy, sph * dx + cph * dy))
        return Kinematics(tips=np.array(tips), bases=np.array(bases), directions=np.array(dirs),
                          palm=np.array([px, py, phi]), wrist_point=np.array([wx, wy]), elbow_point=np.array([ex, ey]))

    def _fk(self, q: np.ndarray) -> Kinematics:
        l1, l2 = self.link_lengths
        arm = self.layout.arm
        sh, el, wr = q[..., arm[0]], q[..., arm[1]], q[..., arm[2]]
        a = q[..., self.layout.abduction]
        slides = q[..., list(self.layout.slides)]
        elbow_pt = np.stack([l1 * np.cos(sh), l1 * np.sin(sh)], axis=-1)
        se = sh + el
        wrist_pt = elbow_pt + np.stack([l2 * np.cos(se), l2 * np.sin(se)], axis=-1)
        phi = se + wr
        cph, sph = np.cos(phi), np.sin(phi)
        palm_xy = wrist_pt + self.palm_offset * np.stack([cph, sph], axis=-1)
        bases_p, dirs_p = self.finger_lines(a)
        tips_p = bases_p + slides[..., None] * dirs_p

        def to_world(v, translate):
            x = cph[..., None] * v[..., 0] - sph[..., None] * v[..., 1]
            y = sph[..., None] * v[..., 0] + cph[..., None] * v[..., 1]
            out = np.stack([x, y], axis=-1)
            return out + palm_xy[..., None, :] if translate else out

        return Kinematics(
            tips=to_world(tips_p, True),
            bases=to_world(bases_p, True),
            directions=to_world(dirs_p, False),
            palm=np.concatenate([palm_xy, phi[..., None]], axis=-1),
            wrist_point=wrist_pt,
            elbow_point=elbow_pt,
        )

    def arm_ik(self, palm) -> ArmIK:
        """Arm joints that put the palm frame at ``palm`` (..., 3) = (x, y, phi).

        Returns both postures (last axis: elbow up, elbow down); joint limits are not checked.
        """
        palm = np.asarray(palm, dtype=float)
        l1, l2 = self.link_lengths
        phi = palm[..., 2]
        wx = palm[..., 0] - self.palm_offset * np.cos(phi)
        wy = palm[..., 1] - self.palm_offset * np.sin(phi)
        r2 = wx * wx + wy * wy
        ce = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        reach = np.abs(ce) <= 1.0 + 1e-12
        e = np.arccos(np.clip(ce, -1.0, 1.0))
        elbow = np.stack([-e, e], axis=-1)
        base_ang = np.arctan2(wy, wx)[..., None]
        shoulder = base_ang - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
        shoulder = wrap_angle(shoulder)
        wrist = wrap_angle(phi[..., None] - shoulder - elbow)
        return ArmIK(shoulder, elbow, wrist, np.stack([reach, reach], axis=-1))
