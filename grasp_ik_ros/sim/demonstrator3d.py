"""A simulated demonstrator for spatial robots (the Panda, the UR5 + Allegro): consistent 3-D grasps.

The planar demonstrator's operator (:mod:`grasp_ik_ros.sim.demonstrator`) in 3-D: per object class
(:mod:`grasp_ik_ros.sim.objects3d`) it has a preferred **grasp type**, **approach direction**,
**hand roll** and **arm posture**, and varies a little from one demonstration to the next.

Grasp types (:data:`GRASP_TYPES_3D`), the thumb (the first finger of a gripper) opposing the others
across the object along the hand's closing axis:

=============  ==================================================================================
``pinch``      fingertips close together (the others' row squeezed to 0.6 of the hand's), shallow:
               near the object's end that faces the hand (depth 0.25 of the hand's reach)
``precision``  fingertips at the hand's own spacing, medium depth (0.45)
``power``      fingertips at the hand's spacing, deep (0.7): the object well inside the hand
=============  ==================================================================================

Approaches: ``top`` (straight down), ``side`` (horizontal, from the robot base towards the
object), ``oblique`` (between the two, 40 degrees below the horizontal). Hand roll: the closing
axis is the object's narrowest direction across the approach (the roll that fits), its sign (which
side the thumb takes) the style's ``thumb_side`` (``'left'`` / ``'right'`` of the approach seen from
above, or towards / away from the base for a top grasp). Arm posture: the style's ``flip`` starts the arm
IK from the home posture (``False``) or from home with the robot's first flippable posture joint
flipped (``True``; :meth:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot.flip_posture`, the UR5's elbow);
an arm with more than 6 joints (the Panda) gets a preferred value of its redundancy joint instead
(``redundancy`` in [-1, 1], a fraction of the half-range about the middle; the null space of the
arm IK pulls it there). The arm posture label (:meth:`Demonstrator3D.arm_posture`) is
:meth:`Robot.posture` plus, for a redundant arm, the redundancy joint's side (``panda_joint3+``).

One demonstration (:meth:`Demonstrator3D.demonstrate`): for the class's grasp types and approaches
in order, a few tries each (approach and roll jittered by ``angle_noise``, the grasp centre by
``offset_noise``): cast rays across the object through the grasp centre (``depth`` behind the
object's face towards the hand; deeper, up to the centre, when the normals do not fit) along the
closing axis -- the thumb's from its side, the others' from theirs at their row offsets, converging
towards the centre line so the fingers wrap round things -- to get the contact points and outward
face normals; refuse when a normal is outside the friction cone of its ray (``friction_margin``
inside); place the palm so the hand's axes match (approach, closing) and the preshaped fingertips'
centroid sits on the contacts' centroid (the arm IK of :mod:`grasp_ik_ros.sim.hand_pose`, from the
posture seed); then the numeric completion (:func:`~grasp_ik_ros.robots.urdf.completion.complete`)
puts each fingertip exactly on its contact with its pad inside the cone, first with the hand joints
only (the palm stays where it was placed), else with every joint; accept when the palm kept its
approach (within 45 degrees), the fingertips are within 1e-9 m of the contacts,
:meth:`Robot.violations` is empty at 1e-9 m and no hand or arm link point (the skeleton's segments,
sampled; a finger's last segment 4 mm outside, on the side of the contact normal, where the finger's
body is) is inside the object (:meth:`Shape.contains`). A grasp in the non-preferred posture is kept
aside as a fallback, as in the planar demonstrator.

The example: contacts = the fingertips by forward kinematics (on the surface, 1e-9 m), normals =
the outward face normals there, the object's shape attached (``ContactSet.shape``, the centre of
mass its volume centroid); contacts sorted by azimuth about the object's centre (so their order is
not the finger order) with the assignment; ``extra``: ``grasp_type``, ``approach``,
``preferred_grasp_type``, ``posture`` (:meth:`Robot.posture`), ``arm_posture``,
``preferred_posture``, ``rejected_attempts``, ``rejections``, ``object_params``.

Self-consistency (:func:`self_consistency`): per class, how often the demonstrator takes the class's
most frequent arm posture, grasp type and contact assignment pattern -- the ceiling for imitation.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.errors import GraspIKError, InvalidParameterError
from grasp_ik_ros.robots.urdf import obstacles
from grasp_ik_ros.robots.urdf.completion import CompletionSettings, CompletionTargets, complete, friction_cosine
from grasp_ik_ros.sim.demonstrator import Attempt, HeldOutQuery
from grasp_ik_ros.sim.hand_pose import HandModel
from grasp_ik_ros.sim.objects3d import (
    OBJECT_CLASSES_3D,
    GraspObject3D,
    HandSize,
    Workspace,
    make_object_3d,
    object_database_3d,
    ray_cast,
)
from grasp_ik_ros.sim.profiles import (
    SPATIAL_POSTURES,
    HabitProfile,
    habit_example,
    observe,
    spatial_closing,
)

_STREAM_DEMO = 11
_STREAM_OBJECTS = 12
_STREAM_HELD_OUT = 13
_STREAM_SHUFFLE = 14
#: Smallest distance (m) between two contacts.
_MIN_CONTACT_GAP = 0.008
#: Samples per skeleton segment in the collision check.
_SEGMENT_SAMPLES = 12
#: The last segment of a finger (to its contact) is checked this far (m) outside, along the contact normal.
_PAD_THICKNESS = 0.004
#: Largest angle (rad) between the hand's approach axis after closing and the approach chosen.
_APPROACH_TOLERANCE = math.radians(45.0)
#: How much of their row spread the fingers' rays keep at the grasp centre (1 = parallel rays).
_SPREAD_KEPT = 0.5
#: The others' row spacing on an object shorter than 1.5 times their spread, as a fraction.
_SHORT_ROW = 0.5
#: The share of their preshape's gap neighbouring fingers keep between their contacts (not closer).
_FINGER_GAP_KEPT = 1.0
#: Restarts of the arm IK from a jittered seed.
_POSE_RESTARTS = 2


@dataclass(frozen=True)
class GraspType3D:
    """A way of grasping: how far into the hand the object goes and how close the fingertips are.

    Attributes:
        name: type name.
        depth: where the contacts are along the approach, as a fraction of the hand's reach
            (fingertips to the nearest point that is not on a finger), capped by the object's extent.
        row_scale: the others' spacing along the row, as a fraction of the preshape's.
    """

    name: str
    depth: float
    row_scale: float


GRASP_TYPES_3D = {
    'pinch': GraspType3D('pinch', 0.25, 0.6),
    'precision': GraspType3D('precision', 0.45, 1.0),
    'power': GraspType3D('power', 0.7, 1.0),
}
#: Approach directions (unit, in the frame of the object's radial direction r and z: a = cos e r - sin e z).
APPROACH_ELEVATION = {'side': 0.0, 'oblique': math.radians(40.0), 'top': math.radians(90.0)}


@dataclass(frozen=True)
class ClassStyle3D:
    """How the operator grasps one class.

    Attributes:
        grasp_types: names in :data:`GRASP_TYPES_3D`, preferred first.
        approaches: names in :data:`APPROACH_ELEVATION`, preferred first.
        thumb_side: ``'left'`` or ``'right'``.
        flip: start the arm from the flipped posture (robots with a flippable posture joint).
        redundancy: preferred value of a redundant arm's redundancy joint, in [-1, 1].
    """

    grasp_types: tuple[str, ...]
    approaches: tuple[str, ...]
    thumb_side: str = 'left'
    flip: bool = False
    redundancy: float = 0.4


CLASS_STYLES_3D: dict[str, ClassStyle3D] = {
    'box': ClassStyle3D(('power', 'precision'), ('top', 'oblique'), 'left', False, 0.4),
    'cylinder': ClassStyle3D(('power', 'precision'), ('side', 'oblique', 'top'), 'left', True, -0.4),
    'sphere': ClassStyle3D(('precision', 'pinch'), ('top', 'oblique'), 'right', False, 0.4),
    'ellipsoid': ClassStyle3D(('precision', 'power'), ('top', 'oblique'), 'left', True, -0.4),
    'capsule': ClassStyle3D(('power', 'precision'), ('top', 'oblique'), 'right', True, 0.4),
    'prism': ClassStyle3D(('pinch', 'precision'), ('oblique', 'top'), 'left', False, -0.4),
}


@dataclass
class _Grasp:
    q: np.ndarray
    grasp_type: str
    approach: str
    normals: np.ndarray
    habit: tuple = ()  # a profile's (posture, side) intended for this grasp's approach


class Demonstrator3D:
    """One consistent simulated operator for a spatial robot (see the module docstring).

    Args:
        robot: a :class:`~grasp_ik_ros.robots.urdf.robot.UrdfRobot` (spatial).
        seed: seed of the operator's variation.
        styles: class -> :class:`ClassStyle3D` (default :data:`CLASS_STYLES_3D`).
        attempts: tries per (grasp type, approach).
        angle_noise: standard deviation of the approach and roll about their rule (rad).
        offset_noise: standard deviation of the grasp centre (m, per axis).
        friction_margin: how far inside the friction cone the contact normals must be (rad).
        replacements: objects of the same class drawn for one that cannot be grasped.
        profile: a 3-D :class:`~grasp_ik_ros.sim.profiles.HabitProfile`: it decides per object
            (and approach) the arm posture and the thumb's side (the styles' grasp types and
            approaches stay); None: today's demonstrator (the styles decide), bit for bit.

    Raises:
        InvalidParameterError: a planar robot, a style naming an unknown grasp type or approach,
            a SCARA profile.
    """

    def __init__(self, robot, seed: int = 0, styles: dict[str, ClassStyle3D] | None = None, attempts: int = 3,
                 angle_noise: float = 0.06, offset_noise: float = 0.003, friction_margin: float = 0.05,
                 replacements: int = 6, profile: HabitProfile | None = None):
        """Check the parameters and read the robot's hand."""
        if profile is not None and getattr(profile, 'kind', '') != 'spatial':
            raise InvalidParameterError('the 3-D demonstrator needs a 3-D habit profile, '
                                        f'got {profile!r}')
        self.profile = profile
        if not getattr(robot, 'spatial', False) or not hasattr(robot, 'kinematics'):
            raise InvalidParameterError('the 3-D demonstrator needs a spatial URDF robot (load_robot(urdf, hand)); '
                                        'for the planar SCARA use grasp_ik_ros.sim.demonstrator')
        self.styles = dict(CLASS_STYLES_3D if styles is None else styles)
        for cls, st in self.styles.items():
            bad = [t for t in st.grasp_types if t not in GRASP_TYPES_3D] + \
                [a for a in st.approaches if a not in APPROACH_ELEVATION]
            if bad or not st.grasp_types or not st.approaches or st.thumb_side not in ('left', 'right'):
                raise InvalidParameterError(f'style of {cls!r}: unknown {bad or st.thumb_side!r}; grasp types '
                                            f'{", ".join(GRASP_TYPES_3D)}, approaches {", ".join(APPROACH_ELEVATION)}, '
                                            'thumb_side left or right')
        friction = float(robot.friction)
        if not 0 <= friction_margin < math.atan(friction):
            raise InvalidParameterError(f'friction_margin must be in [0, atan(friction)), got {friction_margin!r}')
        self.robot = robot
        self.seed = int(seed)
        self.friction = friction
        self.attempts = int(attempts)
        self.angle_noise = float(angle_noise)
        self.offset_noise = float(offset_noise)
        self.friction_margin = float(friction_margin)
        self.replacements = int(replacements)
        self.hand = HandModel(robot)
        self.size = HandSize.of_robot(robot, self.hand.thumb)
        self.workspace = Workspace(robot)
        self._cos_normal = math.cos(math.atan(friction) - friction_margin)
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_DEMO]))
        self._seeds = self._posture_seeds()
        self._preshape_cache: dict = {}
        #: Objects that could not be grasped in the latest :meth:`record` / :meth:`held_out_queries`.
        self.failures: list[tuple[str, str, dict]] = []
        self.last_rejections: dict[str, int] = {}

    # ------------------------------------------------------------------ postures
    def _posture_seeds(self) -> dict[bool, np.ndarray]:
        r = self.robot
        home = r.home_vector.copy()
        flipped = home.copy()
        joints = r.flippable_joints
        if joints:
            flipped = r.flip_posture(home[None], joints[0])[0]
        return {False: home, True: flipped}

    def _seed(self, style: ClassStyle3D) -> np.ndarray:
        q = self._seeds[bool(style.flip)].copy()
        j = self.hand.redundancy
        if j is not None:
            r = self.robot
            mid, half = 0.5 * (r.lower[j] + r.upper[j]), 0.5 * (r.upper[j] - r.lower[j])
            q[j] = mid + float(np.clip(style.redundancy, -1, 1)) * half
        return q

    def arm_posture(self, q) -> str:
        """The posture label: :meth:`Robot.posture`, plus the redundancy joint's side for a redundant arm.

        The side is added only when the robot's posture does not already hold it (the Panda's hand
        description names ``panda_joint3`` as its posture joint): the label is ``panda_joint3+`` either way.
        """
        q = np.asarray(q, dtype=float)
        label = self.robot.posture(q)
        j = self.hand.redundancy
        if j is not None and self.robot.joint_names[j] not in getattr(self.robot, 'posture_joints', ()):
            r = self.robot
            side = '+' if q[j] >= 0.5 * (r.lower[j] + r.upper[j]) else '-'
            label = f'{r.joint_names[j]}{side}' if label == 'default' else f'{label} {r.joint_names[j]}{side}'
        return label

    def preferred_posture(self, object_class: str) -> str:
        """The arm posture label the class's style asks for (of its seed)."""
        return self.arm_posture(self._seed(self.style(object_class)))

    def style(self, object_class: str) -> ClassStyle3D:
        """The style of a class (InvalidParameterError when it has none)."""
        try:
            return self.styles[object_class]
        except KeyError:
            raise InvalidParameterError(f'the 3-D demonstrator has no style for {object_class!r}; known: '
                                        f'{", ".join(self.styles)}') from None

    # ------------------------------------------------------------------ public API
    def make_object(self, object_class: str, rng: np.random.Generator, name: str | None = None) -> GraspObject3D:
        """A random object of a class for this robot (sized to its hand, in its workspace)."""
        return make_object_3d(object_class, rng, self.size, self.workspace, name, self.robot.base_frame)

    def demonstrate(self, obj: GraspObject3D, rng: np.random.Generator | None = None, example_id: str | None = None,
                    stamp: float | None = None) -> Example | None:
        """Grasp one object the operator's way; None when nothing worked (``last_rejections`` says why)."""
        rng = self._rng if rng is None else rng
        style = self.style(obj.object_class)
        book = Attempt()
        habit = None
        if self.profile is None:
            grasp = self._grasp(obj, style, rng, book)
        else:
            grasp, style, habit = self._habit_grasp(obj, style, rng, book)
        self.last_rejections = dict(book.rejections)
        if grasp is None:
            return None
        example_id = example_id or f'demo3d:{obj.name}'
        return self._example(obj, grasp, style, book, example_id, stamp, habit)

    def record(self, count: int, seed: int = 0, classes: Sequence[str] | None = None,
               progress: Callable[[int, int, Example], None] | None = None, id_prefix: str | None = None
               ) -> list[Example]:
        """Demonstrate ``count`` grasps of random objects (classes balanced); ungraspable objects are replaced."""
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise InvalidParameterError(f'count must be an integer >= 0, got {count!r}')
        pool = list(OBJECT_CLASSES_3D if classes is None else classes)
        for cls in pool:
            self.style(cls)
        prefix = f'demo3d_seed{seed}' if id_prefix is None else str(id_prefix)
        obj_rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_OBJECTS]))
        objects = object_database_3d(int(count), obj_rng, self.size, self.workspace, pool, self.robot.base_frame)
        self.failures = []
        out: list[Example] = []
        for index, obj in enumerate(objects):
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_DEMO, int(seed), index]))
            example = self.demonstrate(obj, rng, f'{prefix}:{index}', float(index + 1))
            tries = 0
            while example is None:
                self.failures.append((obj.name, obj.object_class, dict(self.last_rejections)))
                tries += 1
                if tries > 4 * (self.replacements + 1):
                    raise InvalidParameterError(f'could not grasp any of {tries} objects drawn for slot {index}; '
                                                f'classes failing: {sorted({f[1] for f in self.failures})}')
                cls = obj.object_class if tries <= self.replacements else pool[int(obj_rng.integers(len(pool)))]
                obj = self.make_object(cls, obj_rng, f'{cls}_{index:03d}_r{tries}')
                example = self.demonstrate(obj, rng, f'{prefix}:{index}', float(index + 1))
            out.append(example)
            if progress is not None:
                progress(index + 1, int(count), example)
        return out

    def held_out_queries(self, count: int, seed: int = 0, classes: Sequence[str] | None = None
                         ) -> list[HeldOutQuery]:
        """Queries on objects the recordings never saw, with the demonstrator's own grasp; contacts shuffled."""
        pool = list(OBJECT_CLASSES_3D if classes is None else classes)
        obj_rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_HELD_OUT]))
        shuffle = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_SHUFFLE]))
        self.failures = []
        out: list[HeldOutQuery] = []
        drawn = 0
        while len(out) < count and drawn <= 20 * count + 20:
            cls = pool[drawn % len(pool)]
            obj = self.make_object(cls, obj_rng, f'heldout_{cls}_{drawn:03d}')
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_HELD_OUT, int(seed), drawn]))
            drawn += 1
            ex = self.demonstrate(obj, rng, f'heldout3d_seed{seed}:{len(out)}', float(len(out) + 1))
            if ex is None:
                self.failures.append((obj.name, obj.object_class, dict(self.last_rejections)))
                continue
            perm = shuffle.permutation(ex.contacts.n)
            query = ex.contacts.permuted(perm)
            inv = np.argsort(perm)
            known = Example(query, tuple(int(inv[c]) for c in ex.assignment), dict(ex.joints), ex.source,
                            dict(ex.extra))
            out.append(HeldOutQuery(obj, query, known))
        return out

    # ------------------------------------------------------------------ one demonstration
    def _habit_style(self, style: ClassStyle3D, posture: str) -> ClassStyle3D:
        """The style with a profile's posture (``'style'``: its own; ``'!'``: the other seed)."""
        name = posture.lstrip('!')
        own = (style.flip, style.redundancy)
        flip, redundancy = own if name == 'style' else SPATIAL_POSTURES[name]
        if posture.startswith('!'):
            flip, redundancy = not flip, -redundancy
        return replace(style, flip=flip, redundancy=redundancy)

    def _habit_grasp(self, obj: GraspObject3D, style: ClassStyle3D, rng: np.random.Generator,
                     book: Attempt):
        """The profile's grasp: (grasp or None, the style of the preferred posture, the habit)."""
        obs = observe(obj)
        geometric = {'left': 'right', 'right': 'left'}[style.thumb_side]  # the thumb is on -c
        deviates = self.profile.draw(rng)  # one draw per object, for every approach
        choices = {a: self.profile.choose(replace(obs, approach=a), rng, 'style', geometric,
                                          deviates) for a in style.approaches}
        grasp = None
        for k in range(2 if deviates[1] else 1):  # the intended side, then the preferred one
            def habit(a, k=k):
                ch = choices[a]
                return self._habit_style(style, ch.postures[0]), (ch.postures[0], ch.sides[k])
            grasp = self._grasp(obj, style, rng, book, habit)
            if grasp is not None:
                break
        ch = choices[grasp.approach if grasp is not None else style.approaches[0]]
        preferred = self._habit_style(style, ch.posture)
        if grasp is None:
            return None, preferred, None
        want, taken = self.arm_posture(self._seed(preferred)), self.arm_posture(grasp.q)
        habit = {'profile': self.profile.name, 'posture': ch.posture, 'side': ch.side,
                 'posture_label': want, 'intended_posture': grasp.habit[0],
                 'intended_side': grasp.habit[1], 'posture_taken': taken,
                 'side_taken': grasp.habit[1], 'preferred_posture': taken == want,
                 'preferred_side': grasp.habit[1] == ch.side}
        return grasp, preferred, habit

    def _grasp(self, obj: GraspObject3D, style: ClassStyle3D, rng: np.random.Generator,
               book: Attempt, habit: Callable | None = None):
        want = self.arm_posture(self._seed(style))
        fallback = None
        for type_name in style.grasp_types:
            for approach in style.approaches:
                st, choice = (style, ()) if habit is None else habit(approach)
                here = want if habit is None else self.arm_posture(self._seed(st))
                for _ in range(self.attempts):
                    grasp = self._try(obj, st, GRASP_TYPES_3D[type_name], approach, rng, book,
                                      choice)
                    if grasp is None:
                        continue
                    if self.arm_posture(grasp.q) == here:
                        return grasp
                    book.reject('preferred posture not reached')
                    fallback = fallback or grasp
            if fallback is not None:
                return fallback
        return fallback

    def _axes(self, obj: GraspObject3D, style: ClassStyle3D, approach: str,
              rng: np.random.Generator, side: str = ''):
        """World approach a and closing c (unit, perpendicular), by the style's rules plus noise.

        ``side``: a profile's side instead of the style's
        (:func:`~grasp_ik_ros.sim.profiles.spatial_closing`).
        """
        centre = obj.com
        radial = np.array([centre[0], centre[1], 0.0])
        radial = radial / max(np.linalg.norm(radial), 1e-9)
        e = APPROACH_ELEVATION[approach] + rng.normal(0.0, self.angle_noise)
        a = math.cos(e) * radial - math.sin(e) * np.array([0.0, 0.0, 1.0])
        a /= np.linalg.norm(a)
        left = np.cross(np.array([0.0, 0.0, 1.0]), radial)  # left of the approach seen from above
        e1 = left - np.dot(left, a) * a
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        angles = np.linspace(0.0, math.pi, 24, endpoint=False)
        dirs = np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2
        widths = np.array([obj.width(d) for d in dirs])
        # the narrowest direction; among near-ties (round sections) the one nearest the left axis
        ok = widths <= widths.min() * 1.02 + 1e-6
        cand = np.nonzero(ok)[0]
        best = cand[np.argmin(np.minimum(angles[cand], math.pi - angles[cand]))]
        phi = angles[best] + rng.normal(0.0, self.angle_noise)
        c = math.cos(phi) * e1 + math.sin(phi) * e2
        if side:
            c = spatial_closing(c, side, radial, left)
        elif (np.dot(c, left) < 0) != (style.thumb_side == 'right'):
            c = -c  # the thumb (on -c) takes the style's side
        return a, c, float(obj.width(c))

    def _preshape(self, width: float) -> np.ndarray:
        """The seed's hand joints: home, opened towards a limit until the thumb-to-others gap exceeds ``width``."""
        key = round(width, 3)
        if key in self._preshape_cache:
            return self._preshape_cache[key]
        r, hand = self.robot, self.hand.hand
        home = r.home_vector
        best = home
        for limit in (r.upper, r.lower):
            for t in np.linspace(0.0, 1.0, 11):
                q = home.copy()
                q[hand] = home[hand] + t * (limit[hand] - home[hand])
                tips = r.fingertips(q).points
                gap = float(np.linalg.norm(tips[self.hand.others].mean(axis=0) - tips[self.hand.thumb]))
                if gap >= width + 0.01:
                    self._preshape_cache[key] = q[hand]
                    return q[hand]
        self._preshape_cache[key] = best[hand]
        return best[hand]

    def _try(self, obj, style, gtype: GraspType3D, approach: str, rng, book, habit: tuple = ()):
        r, hm = self.robot, self.hand
        a, c, width = self._axes(obj, style, approach, rng, habit[1] if habit else '')
        seed = self._seed(style)
        seed[hm.hand] = self._preshape(width)
        c_loc, a_loc, row_loc, tips_loc = hm.grasp_axes(seed)
        # the contacts: rays across the object along c through the grasp centre
        extent = obj.width(a)
        reach = self._finger_reach(seed)
        far = float(np.max(np.linalg.norm(obj.shape.vertices - obj.com, axis=1))) + 0.05
        front = float(np.min((obj.shape.vertices - obj.com) @ a))  # the object's face towards the hand
        shift = rng.normal(0.0, self.offset_noise, 3)
        row = np.cross(a, c)
        offsets = (tips_loc - tips_loc[hm.others].mean(axis=0)) @ row_loc * gtype.row_scale
        if r.n_fingers > 2 and obj.width(row) < 1.5 * np.ptp(offsets[hm.others]):  # a short object: fingers closer
            offsets = offsets * _SHORT_ROW
        offsets = self._spread_out(offsets, tips_loc)
        closing = np.array([c if k == hm.thumb else -c for k in range(r.n_fingers)])
        preferred = min(gtype.depth * reach, 0.5 * extent)
        found, reason = None, ''
        for depth in np.linspace(preferred, 0.5 * extent, 4):  # the style's depth, else deeper (round sections)
            centre = obj.com + (front + depth) * a + shift
            origins = np.array([centre - far * c if k == hm.thumb else centre + offsets[k] * row + far * c
                                for k in range(r.n_fingers)])
            # the others' rays converge towards the grasp centre's line (a hand wraps round things): each aims
            # at the centre moved by _SPREAD_KEPT of its row offset
            press = np.array(closing)
            press[hm.others] = far * closing[hm.others] - (1.0 - _SPREAD_KEPT) * offsets[hm.others, None] * row
            press /= np.linalg.norm(press, axis=1)[:, None]
            dist, points, normals = ray_cast(obj.shape, origins, press)
            if not np.all(np.isfinite(dist)):
                reason = 'a finger misses the object'
                continue
            if np.any(np.sum(press * -normals, axis=1) < self._cos_normal):
                reason = 'a contact normal outside the friction cone'
                continue
            found = points, normals
            break
        if found is None:
            book.reject(reason)  # one rejection per try (the deepest depth's reason)
            return None
        points, normals = found
        gaps = np.linalg.norm(points[:, None] - points[None], axis=2) + np.eye(r.n_fingers)
        if gaps.min() < _MIN_CONTACT_GAP:
            book.reject('contacts coincide')
            return None
        # the palm pose: hand axes (c_loc, a_loc, row_loc) onto (c, a, row); tip centroid onto the contacts'
        rot = np.stack([c, a, row], axis=1) @ np.stack([c_loc, a_loc, row_loc], axis=1).T
        target = np.eye(4)
        target[:3, :3] = rot
        target[:3, 3] = points.mean(axis=0) - rot @ tips_loc.mean(axis=0)
        pose = hm.solve_pose(target, seed)
        for _ in range(_POSE_RESTARTS):  # from the seed jittered (the null space still pulls towards the seed)
            if pose.ok:
                break
            start = seed.copy()
            start[hm.arm] += rng.normal(0.0, 0.4, int(hm.arm.sum()))
            pose = hm.solve_pose(target, start, rest=seed)
        if not pose.ok:
            book.reject('arm cannot place the hand')
            return None
        settings = CompletionSettings(iterations=80, tolerance=1e-11)
        targets = CompletionTargets(points[None], -normals[None], friction_cosine(self.friction))
        # close the hand with the palm where it was placed; only if that fails let the arm move too
        q, converged, _ = complete(r.kinematics, pose.q[None], hm.hand, targets, settings)
        if not converged[0]:
            q, converged, _ = complete(r.kinematics, pose.q[None], np.ones(len(r.joints), dtype=bool), targets,
                                       settings)
        q = q[0]
        if not converged[0]:
            book.reject('fingers cannot close on the contacts')
            return None
        palm = hm.palm_pose(q)
        if np.dot(palm[:3, :3] @ a_loc, a) < math.cos(_APPROACH_TOLERANCE):
            book.reject('the hand turned away from its approach while closing')
            return None
        problem = self._check(obj, q, points, normals)
        if problem:
            book.reject(problem)
            return None
        return _Grasp(q, gtype.name, approach, normals, habit)

    def _spread_out(self, offsets: np.ndarray, tips_loc: np.ndarray) -> np.ndarray:
        """The row offsets widened so that neighbouring fingers keep :data:`_FINGER_GAP_KEPT` of their preshape gap.

        Closer, the fingers' own links touch (the Allegro's are 27.5 mm wide, 45 mm apart).
        """
        others = np.flatnonzero(self.hand.others)
        if len(others) < 2:
            return offsets
        order = others[np.argsort(offsets[others])]
        gaps = np.diff(offsets[order])
        natural = np.linalg.norm(np.diff(tips_loc[order], axis=0), axis=1)
        if not np.all(gaps > 0):
            return offsets
        scale = float(np.max(_FINGER_GAP_KEPT * natural / gaps))
        return offsets * scale if scale > 1.0 else offsets

    def _finger_reach(self, q: np.ndarray) -> float:
        """How far (m) the fingers reach beyond their bases along the approach: the least over the fingers."""
        _c, a_loc, _row, _tips = self.hand.grasp_axes(q)
        rot = self.hand.palm_pose(q)[:3, :3]
        a = rot @ a_loc
        return float(min(np.dot(chain[-1] - chain[1], a) for _name, chain in self.robot.skeleton(q)[1:]))

    def _check(self, obj: GraspObject3D, q: np.ndarray, points: np.ndarray, normals: np.ndarray) -> str:
        r = self.robot
        tips = r.fingertips(q).points
        if float(np.max(np.linalg.norm(tips - points, axis=1))) > 1e-9:
            return 'fingertip off the surface'
        try:
            cs = ContactSet.create(tips, normals, frame_id=r.base_frame, spatial=True, shape=obj.shape)
        except GraspIKError:
            return 'contacts coincide'
        obstacles.attach(cs, (obj.table,), ('the table',))
        found = r.violations(q, cs, tuple(range(r.n_fingers)), self.friction, tol=1e-9)
        if found:
            return next((f'collision: {v}' for v in found if 'inside' in v or 'collide' in v),
                        'forward kinematics check failed')
        if getattr(r, 'collision', None) is not None and r.collision.geometries:
            return ''  # the links' own geometry was checked: the skeleton's samples below are its stand-in
        t = np.linspace(0.0, 1.0, _SEGMENT_SAMPLES)[:, None]
        samples = []
        for k, (_name, chain) in enumerate(r.skeleton(q)):
            for i, (p0, p1) in enumerate(zip(chain[:-1], chain[1:])):
                seg = p0 + t * (p1 - p0)
                if k > 0 and i == len(chain) - 2:  # the pad's segment: the finger body is on the outer side
                    seg = seg + _PAD_THICKNESS * normals[k - 1]
                samples.append(seg)
        if np.any(obj.shape.contains(np.vstack(samples))):
            return 'hand inside the object'
        return ''

    # ------------------------------------------------------------------ the example
    def _example(self, obj, grasp: _Grasp, style: ClassStyle3D, book: Attempt, example_id: str,
                 stamp: float | None, habit: dict | None = None) -> Example:
        r = self.robot
        tips = r.fingertips(grasp.q).points
        com = obj.com
        order = np.argsort(np.arctan2(tips[:, 1] - com[1], tips[:, 0] - com[0]), kind='stable')
        inv = np.argsort(order)
        assignment = tuple(int(inv[i]) for i in range(r.n_fingers))
        cs = ContactSet.create(tips[order], grasp.normals[order], frame_id=r.base_frame, stamp=stamp, spatial=True,
                               shape=obj.shape, meta={'object_name': obj.name, 'object_class': obj.object_class})
        obstacles.attach(cs, (obj.table,), ('the table',))
        posture = self.arm_posture(grasp.q)
        extra = {
            'grasp_type': grasp.grasp_type,
            'approach': grasp.approach,
            'preferred_grasp_type': grasp.grasp_type == style.grasp_types[0],
            'posture': r.posture(grasp.q),
            'arm_posture': posture,
            'preferred_posture': posture == self.arm_posture(self._seed(style)),
            'rejected_attempts': book.count,
            'rejections': dict(book.rejections),
            'object_params': {k: v for k, v in obj.params.items() if isinstance(v, (int, float, str))},
        }
        source = ExampleSource(example_id, obj.name, obj.object_class, '', float(stamp or 0.0))
        if habit is not None:
            cs, source, extra = habit_example(cs, source, extra, habit, self.profile)
        return Example(cs, assignment, r.as_dict(grasp.q), source, extra)


def self_consistency(examples: Sequence[Example]) -> dict:
    """Per class and overall: the share of examples with the class's most frequent arm posture, grasp type, assignment.

    Returns:
        ``{'classes': {cls: {'count', 'posture', 'grasp_type', 'assignment'}}, 'posture', 'grasp_type',
        'assignment', 'preferred_posture'}`` (shares in [0, 1]; overall = weighted by count).
    """
    by_class: dict[str, list[Example]] = {}
    for ex in examples:
        by_class.setdefault(ex.source.object_class, []).append(ex)
    out: dict = {'classes': {}}
    totals = Counter()
    for cls, exs in sorted(by_class.items()):
        row = {'count': len(exs)}
        for key, value in (('posture', lambda e: e.extra.get('arm_posture')),
                           ('grasp_type', lambda e: e.extra.get('grasp_type')),
                           ('assignment', lambda e: tuple(e.assignment))):
            top = Counter(value(e) for e in exs).most_common(1)[0][1]
            row[key] = top / len(exs)
            totals[key] += top
        out['classes'][cls] = row
    n = max(len(examples), 1)
    for key in ('posture', 'grasp_type', 'assignment'):
        out[key] = totals[key] / n
    out['preferred_posture'] = float(np.mean([bool(e.extra.get('preferred_posture')) for e in examples])) \
        if examples else 0.0
    return out
