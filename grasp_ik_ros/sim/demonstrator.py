"""A simulated human demonstrator: the paper's simulation environment (Sec. V).

The paper's user operated the robot in simulation and grasped 50 random objects. This module
plays that user as *one consistent operator*: it has, per object class, a preferred grasp type
and a preferred arm posture, approaches from the side facing the robot base, and varies a little
from one demonstration to the next. Everything is deterministic given the seeds.

Grasp types (:data:`GRASP_TYPES`; ``a`` = abduction, rad):

============== ============================================ ===============================
type           hand placement                               abduction
============== ============================================ ===============================
spread         approach along the base-to-object direction  N(0.32, 0.025) in [0.25, 0.40]
               (radial), fingers closed around the object
spread_narrow  the same, less spread (a fallback)           N(0.18, 0.02) in [0.12, 0.24]
parallel       fingers on a long face, thumb on the         exactly 0
               opposite side: across the narrow side
pinch          fingers on one face, thumb on the opposite   N(0.12, 0.012) in [0.08, 0.16]
               vertex (or face)
pinch_parallel the same at abduction 0 (a fallback)         exactly 0
narrow_face    fingers tilted onto a long face (boxes too   N(0.20, 0.02) in [0.15, 0.25]
               small for the parallel grasp)
tee            fingers on the longest face (a T's bar),     N(0.12, 0.012) in [0.08, 0.16]
               thumb on the opposite face (the stem's end)
tee_mirror     thumb on the longest face, fingers on the    N(0.12, 0.012) in [0.08, 0.16]
               far side (under a T's bar, by the stem)
hook           thumb on a concave face (in the concavity),  N(0.12, 0.012) in [0.08, 0.16]
               fingers on the far side
notch          thumb on the deepest concave face (a notch's N(0.30, 0.025) in [0.24, 0.38]
               bottom), fingers spread around the far rim
============== ============================================ ===============================

Class styles (:data:`CLASS_STYLES`): grasp types in order of preference, and the elbow posture
(``up`` = elbow joint < 0, see :mod:`grasp_ik_ros.robots.scara.model`):

==================================================== ======================================= =====
classes                                              grasp types (preferred first)           elbow
==================================================== ======================================= =====
circle, ellipse, regular_polygon, irregular_polygon  spread, spread_narrow, parallel         up
square, rectangle                                    parallel, narrow_face                   down
triangle                                             pinch, pinch_parallel                   up
t_shape                                              tee, tee_mirror, parallel,              down
                                                     spread_narrow
l_shape                                              hook, parallel, spread_narrow           down
notched_disc                                         notch, spread, parallel                 down
==================================================== ======================================= =====

One demonstration (:meth:`Demonstrator.demonstrate`):

1. For the class's grasp types in order, up to ``attempts`` tries each: draw the abduction;
   choose the palm angle: *radial* types approach along the direction from the robot base to
   the object's centre (the side facing the base), tried again turned by +-0.2, +-0.4,
   +-0.6 rad; *face* types align the palm with a face of the object (the fingers' -- or the
   thumb's -- closing direction along the face's inward normal), faces tried in order of how
   close their approach is to radial, then again turned by +-0.15 rad; add
   N(0, ``approach_noise``) to the palm angle.
2. Place the hand: on a grid of object positions in the palm frame (``grid_step``), close each
   finger along its line until it touches the contour (ray casting from the finger base along
   its closing direction: slide = hit distance) and keep the placements where every slide is
   within its limits (``slide_margin`` inside), every finger closes inside its friction cone
   (``friction_margin`` rad inside the cone of ``friction``), the contacts are apart, no finger
   base is inside the object, the palm plate clears the object by ``clearance`` and, for face
   types, the fingers (or the thumb) touch the chosen face. For types with a thumb on a vertex,
   placements that put the thumb's line exactly through a corner are added. The operator then
   takes the feasible placement nearest to the middle of the feasible set, moved by
   N(0, ``offset_noise``) per axis, refined on a finer grid.
3. Solve the arm for that palm pose (``robot.arm_ik``); the preferred elbow posture must be
   within reach and the joint limits. If only the other posture is, that grasp is kept aside:
   it is used only when no try of the same grasp type works with the preferred posture (the
   grasp type matters more to this operator than the posture).
4. The contacts are the fingertips by forward kinematics (they lie on the contour, within 1e-12 m)
   with the contour's outward normals there (at a corner, the mean of the two edge normals), and
   the example must pass :meth:`grasp_ik_ros.core.robot.Robot.violations` at 1e-9 m. Contacts are stored
   sorted by their angle around the object's centre of mass (so their order is not the finger
   order) with the assignment (``assignment[i]`` = contact of finger i).

Every failed try is a *rejected attempt*, counted by reason in ``example.extra['rejections']``.
An object none of whose grasp types works is not grasped (:meth:`Demonstrator.demonstrate`
returns None); :meth:`Demonstrator.record` then draws another object of the same class (up to
``replacements`` times) and then objects of the other classes for that slot;
:attr:`Demonstrator.failures` lists every object that could not be grasped.

Per-demonstration information in ``example.extra``: ``grasp_type``, ``preferred_grasp_type``
(bool), ``posture`` (``'elbow_up'``/``'elbow_down'``), ``preferred_posture`` (bool),
``rejected_attempts``, ``rejections`` (reason -> count), ``approach_deviation`` (palm angle minus the
radial direction, rad), ``object_pose`` and ``object_params``.

Held-out queries (:meth:`Demonstrator.held_out_queries`): new objects of the same classes (new
sizes and poses, from a random stream the recording never uses) with the demonstrator's own
grasp as the known answer and its contacts shuffled. :mod:`grasp_ik_ros.sim.objects` has no class the
recording does not use by default (all of :data:`~grasp_ik_ros.sim.objects.OBJECT_CLASSES`), so there
are no new shapes unless the recording was restricted with ``classes``; the held-out set can then
name other classes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.example import Example, ExampleSource
from grasp_ik_ros.core.geometry import ContourGeometry, convex_hull, rotation
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.robots.scara.model import RobotModel, wrap_angle
from grasp_ik_ros.sim.objects import OBJECT_CLASSES, GraspObject, make_object, object_database
from grasp_ik_ros.sim.profiles import (
    PLANAR_SIDES,
    HabitProfile,
    habit_example,
    observe,
    planar_side,
)

__all__ = [
    'CLASS_STYLES',
    'ClassStyle',
    'Demonstrator',
    'Failure',
    'GRASP_TYPES',
    'GraspType',
    'HeldOutQuery',
]

#: Random streams (second SeedSequence entry) of the demonstrations and the object draws.
_STREAM_DEMO = 1
_STREAM_OBJECTS = 2
_STREAM_HELD_OUT = 3
_STREAM_SHUFFLE = 4
#: Palm-angle offsets (rad) of the successive tries of a radial grasp type.
_RADIAL_SCHEDULE = (0.0, 0.2, -0.2, 0.4, -0.4, 0.6, -0.6)
#: Palm-angle offsets (rad) of the successive rounds over the faces of a face grasp type.
_FACE_SCHEDULE = (0.0, 0.15, -0.15)
#: Smallest distance (m) between two contacts of a demonstrated grasp.
_MIN_CONTACT_GAP = 0.006
#: Corners sharper than this turn (rad) are candidate thumb vertices.
_CORNER_TURN = 0.35


@dataclass(frozen=True)
class GraspType:
    """A way of grasping (see the module docstring's table).

    Attributes:
        name: type name.
        abduction: mean abduction (rad).
        abduction_std: spread of the abduction from one demonstration to the next (rad).
        abduction_range: the abduction is clipped to this range.
        orientation: ``'radial'`` (approach from the base side), ``'fingers_on_face'`` (the
            fingers close on a face), ``'thumb_on_face'`` (the thumb closes on a face) or
            ``'either_on_face'`` (either).
        faces: faces a face orientation may use: ``'long'`` (contour edges on the convex hull at
            least 0.9 times the longest such edge), ``'hull'`` (every contour edge on the hull at
            least 0.01 m long), ``'concave'`` (contour edges off the hull, at least 0.006 m long) or
            ``'deepest'`` (the concave edges whose midpoint is at least 0.9 times as deep inside the
            hull as the deepest one's).
        vertex_thumb: also try placements with the thumb exactly on a corner.
    """

    name: str
    abduction: float
    abduction_std: float
    abduction_range: tuple[float, float]
    orientation: str
    faces: str = 'long'
    vertex_thumb: bool = False

    def sample_abduction(self, rng: np.random.Generator) -> float:
        """One abduction value for a demonstration."""
        lo, hi = self.abduction_range
        if self.abduction_std <= 0.0 or hi <= lo:
            return float(self.abduction)
        return float(np.clip(rng.normal(self.abduction, self.abduction_std), lo, hi))


@dataclass(frozen=True)
class ClassStyle:
    """How the operator grasps one object class.

    Attributes:
        grasp_types: names in :data:`GRASP_TYPES`, preferred first.
        elbow: preferred posture, ``'up'`` (elbow joint < 0) or ``'down'``.
    """

    grasp_types: tuple[str, ...]
    elbow: str


GRASP_TYPES: dict[str, GraspType] = {
    'spread': GraspType('spread', 0.32, 0.025, (0.25, 0.40), 'radial'),
    'spread_narrow': GraspType('spread_narrow', 0.18, 0.02, (0.12, 0.24), 'radial'),
    'parallel': GraspType('parallel', 0.0, 0.0, (0.0, 0.0), 'fingers_on_face', 'long'),
    'pinch': GraspType('pinch', 0.12, 0.012, (0.08, 0.16), 'fingers_on_face', 'hull', vertex_thumb=True),
    'pinch_parallel': GraspType('pinch_parallel', 0.0, 0.0, (0.0, 0.0), 'fingers_on_face', 'hull',
                                vertex_thumb=True),
    'narrow_face': GraspType('narrow_face', 0.20, 0.02, (0.15, 0.25), 'fingers_on_face', 'long'),
    'tee': GraspType('tee', 0.12, 0.012, (0.08, 0.16), 'fingers_on_face', 'long'),
    'tee_mirror': GraspType('tee_mirror', 0.12, 0.012, (0.08, 0.16), 'thumb_on_face', 'long'),
    'hook': GraspType('hook', 0.12, 0.012, (0.08, 0.16), 'thumb_on_face', 'concave'),
    'notch': GraspType('notch', 0.30, 0.025, (0.24, 0.38), 'thumb_on_face', 'deepest'),
}

_ROUND = ClassStyle(('spread', 'spread_narrow', 'parallel'), 'up')
CLASS_STYLES: dict[str, ClassStyle] = {
    'circle': _ROUND,
    'ellipse': _ROUND,
    'regular_polygon': _ROUND,
    'irregular_polygon': _ROUND,
    'square': ClassStyle(('parallel', 'narrow_face'), 'down'),
    'rectangle': ClassStyle(('parallel', 'narrow_face'), 'down'),
    'triangle': ClassStyle(('pinch', 'pinch_parallel'), 'up'),
    't_shape': ClassStyle(('tee', 'tee_mirror', 'parallel', 'spread_narrow'), 'down'),
    'l_shape': ClassStyle(('hook', 'parallel', 'spread_narrow'), 'down'),
    'notched_disc': ClassStyle(('notch', 'spread', 'parallel'), 'down'),
}


@dataclass(frozen=True)
class Failure:
    """An object the demonstrator could not grasp.

    Attributes:
        object_name: the object's name.
        object_class: its class.
        rejections: reason -> number of rejected attempts.
    """

    object_name: str
    object_class: str
    rejections: dict


class HeldOutQuery(NamedTuple):
    """A query with a known answer (unpacks as ``obj, contacts, example``).

    Attributes:
        object: the held-out object (a planar GraspObject, or sim.objects3d's GraspObject3D).
        contacts: the demonstrator's contacts, shuffled (the query to solve).
        example: the demonstrator's own grasp, its contacts in the query's order (so its
            ``assignment`` is directly comparable to a solver's).
    """

    object: GraspObject
    contacts: ContactSet
    example: Example


@dataclass
class Attempt:
    """Bookkeeping of one demonstration: why its attempts were rejected (the planar and 3-D demonstrators)."""

    rejections: dict = field(default_factory=dict)

    def reject(self, reason: str) -> None:
        self.rejections[reason] = self.rejections.get(reason, 0) + 1

    @property
    def count(self) -> int:
        return int(sum(self.rejections.values()))


@dataclass
class _Grasp:
    """A hand placement that passed the checks, with its arm solution."""

    q: np.ndarray
    grasp_type: str
    posture: str
    approach_deviation: float


class Demonstrator:
    """One consistent simulated operator (see the module docstring).

    Args:
        robot: the robot model.
        seed: seed of the operator's per-demonstration variation.
        friction: friction coefficient the grasps must respect.
        styles: class name -> :class:`ClassStyle` (default :data:`CLASS_STYLES`).
        attempts: tries per grasp type before the next type.
        approach_noise: standard deviation of the palm angle about its rule (rad).
        offset_noise: standard deviation of the hand placement about the middle of the
            feasible placements (m, per axis).
        friction_margin: how far inside the friction cone every finger closes (rad).
        slide_margin: how far inside its stroke every finger ends (m).
        clearance: smallest gap between the palm plate and the object (m).
        grid_step: spacing of the placement grid (m); refined four times around the choice.
        reach_margin: how far inside the arm's reach the wrist point must be (m).
        replacements: objects of the same class drawn for one that cannot be grasped.
        profile: a SCARA :class:`~grasp_ik_ros.sim.profiles.HabitProfile`: it decides per
            object the elbow posture and the thumb's side before the grasp search (the styles'
            grasp types stay); None: today's demonstrator (the styles decide), bit for bit.

    Raises:
        InvalidParameterError: for a bad parameter, a style naming an unknown grasp type, a 3-D
            profile.
    """

    def __init__(self, robot: RobotModel, seed: int = 0, friction: float = DEFAULT_FRICTION,
                 styles: dict[str, ClassStyle] | None = None, attempts: int = 6, approach_noise: float = 0.05,
                 offset_noise: float = 0.002, friction_margin: float = 0.02, slide_margin: float = 0.003,
                 clearance: float = 0.002, grid_step: float = 0.003, reach_margin: float = 0.005,
                 replacements: int = 3, profile: HabitProfile | None = None):
        """Check the parameters."""
        if profile is not None and getattr(profile, 'kind', '') != 'planar':
            raise InvalidParameterError('the planar demonstrator needs a SCARA habit profile, '
                                        f'got {profile!r}')
        self.profile = profile
        if isinstance(friction, bool) or not isinstance(friction, (int, float)) or not math.isfinite(friction) \
                or friction < 0:
            raise InvalidParameterError(f'friction must be a finite number >= 0, got {friction!r}')
        if not math.isfinite(friction_margin) or friction_margin < 0 \
                or (friction > 0 and friction_margin >= math.atan(friction)):
            raise InvalidParameterError(f'friction_margin must be in [0, atan(friction)) = '
                                        f'[0, {math.atan(friction):.3f}), got {friction_margin!r}')
        for name, value in (('approach_noise', approach_noise), ('offset_noise', offset_noise),
                            ('slide_margin', slide_margin), ('clearance', clearance), ('reach_margin', reach_margin)):
            if not math.isfinite(value) or value < 0:
                raise InvalidParameterError(f'{name} must be a finite number >= 0, got {value!r}')
        if not (grid_step > 0 and math.isfinite(grid_step)):
            raise InvalidParameterError(f'grid_step must be > 0, got {grid_step!r}')
        if int(attempts) < 1 or int(replacements) < 0:
            raise InvalidParameterError('attempts must be >= 1 and replacements >= 0')
        self.styles = dict(CLASS_STYLES if styles is None else styles)
        for cls, style in self.styles.items():
            unknown = [t for t in style.grasp_types if t not in GRASP_TYPES]
            if unknown or not style.grasp_types:
                raise InvalidParameterError(f'style of {cls!r} names unknown grasp types {unknown}; '
                                            f'known: {", ".join(GRASP_TYPES)}')
            if style.elbow not in ('up', 'down'):
                raise InvalidParameterError(f'style of {cls!r}: elbow must be "up" or "down", got {style.elbow!r}')
        self.robot = robot
        self.seed = int(seed)
        self.friction = float(friction)
        self.attempts = int(attempts)
        self.approach_noise = float(approach_noise)
        self.offset_noise = float(offset_noise)
        self.friction_margin = float(friction_margin)
        self.slide_margin = float(slide_margin)
        self.clearance = float(clearance)
        self.grid_step = float(grid_step)
        self.reach_margin = float(reach_margin)
        self.replacements = int(replacements)
        self._cos_limit = math.cos(max(math.atan(self.friction) - self.friction_margin, 0.0))
        self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_DEMO]))
        self._slide_lo = robot.lower[4:] + self.slide_margin
        self._slide_hi = robot.upper[4:] - self.slide_margin
        l1, l2 = robot.link_lengths
        elbow = robot.joints[1]
        e_max = min(max(abs(elbow.lower), abs(elbow.upper)), math.pi)
        #: Radii (m) of the wrist point the arm reaches with the reach margin.
        self._reach = (math.sqrt(l1 * l1 + l2 * l2 + 2 * l1 * l2 * math.cos(e_max)) + self.reach_margin,
                       l1 + l2 - self.reach_margin)
        #: Objects that could not be grasped in the latest :meth:`record` or :meth:`held_out_queries`.
        self.failures: list[Failure] = []
        #: Reasons (reason -> count) of the rejected attempts of the latest :meth:`demonstrate`.
        self.last_rejections: dict[str, int] = {}

    # ------------------------------------------------------------------ public API
    def style(self, object_class: str) -> ClassStyle:
        """The style of a class (InvalidParameterError when the class has none)."""
        try:
            return self.styles[object_class]
        except KeyError:
            raise InvalidParameterError(
                f'the demonstrator has no style for object class {object_class!r}; known: {", ".join(self.styles)}'
            ) from None

    def demonstrate(self, obj: GraspObject, rng: np.random.Generator | None = None, example_id: str | None = None,
                    stamp: float | None = None) -> Example | None:
        """Grasp one object the way this operator does.

        Args:
            obj: the object (placed in the base frame).
            rng: the random generator of this demonstration's variation; default the
                demonstrator's own (successive calls then differ).
            example_id: the example's id (default ``'demo:<object name>'``).
            stamp: the contact set's stamp (s), or None.

        Returns:
            The example, or None when no grasp type worked (then ``self.last_rejections`` says why).
        """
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
        example_id = example_id or f'demo:{obj.name}'
        return self._example(obj, grasp, style, book, example_id, stamp, habit)

    def record(self, count: int, seed: int = 0, classes: Sequence[str] | None = None,
               progress: Callable[[int, int, Example], None] | None = None, id_prefix: str | None = None
               ) -> list[Example]:
        """Demonstrate ``count`` grasps of random objects (the paper's 50-object session).

        Objects come from :func:`~grasp_ik_ros.sim.objects.object_database` (classes balanced, then
        shuffled) with ``seed``; an object that cannot be grasped is replaced (see the module
        docstring) and listed in :attr:`failures`. The result depends only on ``count``,
        ``seed``, ``classes``, the demonstrator's seed and parameters, and the robot.

        Args:
            count: number of examples (>= 0).
            seed: seed of the object draws.
            classes: object classes to use (default all of :data:`~grasp_ik_ros.sim.objects.OBJECT_CLASSES`).
            progress: called as ``progress(done, count, example)`` after each example.
            id_prefix: example ids are ``'<id_prefix>:<index>'`` (default ``'demo_seed<seed>'``).

        Returns:
            The examples, stamped 1, 2, ... s.

        Raises:
            InvalidParameterError: for a bad count or class.
        """
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise InvalidParameterError(f'count must be an integer >= 0, got {count!r}')
        pool = list(OBJECT_CLASSES if classes is None else classes)
        for cls in pool:
            self.style(cls)
        prefix = f'demo_seed{seed}' if id_prefix is None else str(id_prefix)
        obj_rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_OBJECTS]))
        objects = object_database(int(count), obj_rng, pool)
        self.failures = []
        out: list[Example] = []
        for index, obj in enumerate(objects):
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_DEMO, int(seed), index]))
            base_name, base_class = obj.name, obj.object_class
            example = self.demonstrate(obj, rng, f'{prefix}:{index}', float(index + 1))
            tries = 0
            while example is None:
                self.failures.append(Failure(obj.name, obj.object_class, dict(self.last_rejections)))
                tries += 1
                if tries > 4 * (self.replacements + 1):
                    raise InvalidParameterError(
                        f'could not grasp any of {tries} objects drawn for slot {index} ({base_name}); the robot '
                        f'cannot hold these classes: {sorted({f.object_class for f in self.failures})}')
                if tries <= self.replacements:  # another object of the same class
                    obj = _renamed(make_object(base_class, obj_rng), f'{base_name}_r{tries}')
                else:  # this class keeps failing: fill the slot from the others
                    others = [c for c in pool if c != base_class] or pool
                    cls = others[int(obj_rng.integers(len(others)))]
                    obj = _renamed(make_object(cls, obj_rng), f'{cls}_for_{base_name}_{tries}')
                example = self.demonstrate(obj, rng, f'{prefix}:{index}', float(index + 1))
            out.append(example)
            if progress is not None:
                progress(index + 1, int(count), example)
        return out

    def held_out_queries(self, count: int, seed: int = 0, classes: Sequence[str] | None = None
                         ) -> list[HeldOutQuery]:
        """Queries with a known answer, on objects the recordings never saw.

        The objects (classes balanced, new sizes and poses) come from a random stream that
        :meth:`record` never uses; each is grasped by this demonstrator, and its contacts are
        shuffled. Objects that cannot be grasped are skipped (listed in :attr:`failures`) and
        replaced by further draws, so ``count`` queries are returned.

        Args:
            count: number of queries (>= 0).
            seed: seed of the held-out objects and the shuffles.
            classes: classes to draw (default all of :data:`~grasp_ik_ros.sim.objects.OBJECT_CLASSES`).

        Returns:
            The queries.
        """
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise InvalidParameterError(f'count must be an integer >= 0, got {count!r}')
        pool = list(OBJECT_CLASSES if classes is None else classes)
        for cls in pool:
            self.style(cls)
        obj_rng = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_HELD_OUT]))
        shuffle = np.random.default_rng(np.random.SeedSequence([int(seed), _STREAM_SHUFFLE]))
        self.failures = []
        out: list[HeldOutQuery] = []
        drawn = 0
        while len(out) < count:
            if drawn > 20 * count + 20:
                break
            cls = pool[drawn % len(pool)]
            obj = _renamed(make_object(cls, obj_rng), f'heldout_{cls}_{drawn:03d}')
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, _STREAM_HELD_OUT, int(seed), drawn]))
            drawn += 1
            ex = self.demonstrate(obj, rng, f'heldout_seed{seed}:{len(out)}', float(len(out) + 1))
            if ex is None:
                self.failures.append(Failure(obj.name, obj.object_class, dict(self.last_rejections)))
                continue
            perm = shuffle.permutation(ex.contacts.n)  # query contact j = example contact perm[j]
            query = ex.contacts.permuted(perm)
            inv = np.argsort(perm)
            assignment = tuple(int(inv[c]) for c in ex.assignment)
            known = Example(query, assignment, dict(ex.joints), ex.source, dict(ex.extra))
            out.append(HeldOutQuery(obj, query, known))
        return out

    # ------------------------------------------------------------------ one demonstration
    def _habit_grasp(self, obj: GraspObject, style: ClassStyle, rng: np.random.Generator,
                     book: Attempt):
        """The profile's grasp: (grasp or None, the style of the preferred elbow, the habit)."""
        choice = self.profile.choose(observe(obj), rng, style.elbow, 'right')
        intended = ClassStyle(style.grasp_types, choice.postures[0])
        strict = self.profile.side is not None  # faces on the side's half only, then any face
        grasp, side, only = None, choice.sides[0], strict
        for side, only in [(s, strict) for s in choice.sides] + [(choice.side, False)] * strict:
            grasp = self._grasp(obj, intended, rng, book, PLANAR_SIDES[side], only)
            if grasp is not None:
                break
        preferred = ClassStyle(style.grasp_types, choice.posture)
        if grasp is None:
            return None, preferred, None
        taken = grasp.posture.removeprefix('elbow_')
        habit = {'profile': self.profile.name, 'posture': choice.posture, 'side': choice.side,
                 'intended_posture': choice.postures[0], 'intended_side': side,
                 'posture_taken': taken, 'side_taken': planar_side(grasp.approach_deviation),
                 'preferred_posture': taken == choice.posture,
                 'preferred_side': side == choice.side and only == strict,
                 'side_fallback': only != strict}
        return grasp, preferred, habit

    def _grasp(self, obj: GraspObject, style: ClassStyle, rng: np.random.Generator, book: Attempt,
               turn: float = 0.0, strict: bool = False) -> _Grasp | None:
        centre = obj.com
        radial = math.atan2(centre[1], centre[0])
        ref = radial + turn if turn else radial  # the reference approach (a profile's side)
        local = obj.contour - centre
        faces = {}
        for type_name in style.grasp_types:
            gtype = GRASP_TYPES[type_name]
            other: _Grasp | None = None
            if gtype.orientation != 'radial' and gtype.faces not in faces:
                faces[gtype.faces] = _faces(obj.contour, gtype.faces)
            for k in range(self.attempts):
                a = gtype.sample_abduction(rng)
                face, who = None, ''
                if gtype.orientation == 'radial':
                    phi = ref + _RADIAL_SCHEDULE[k % len(_RADIAL_SCHEDULE)]
                else:
                    cands = _ordered_faces(faces[gtype.faces], gtype.orientation, ref)
                    if strict:  # a profile's side: only faces within 60 degrees of its approach
                        cands = [f for f in cands if abs(wrap_angle(f[2] - ref)) <= math.pi / 3]
                    if not cands:
                        book.reject('no suitable face')
                        break
                    face, who, phi = cands[k % len(cands)]
                    phi += _FACE_SCHEDULE[(k // len(cands)) % len(_FACE_SCHEDULE)]
                phi = float(wrap_angle(phi + rng.normal(0.0, self.approach_noise))) if self.approach_noise > 0 \
                    else float(wrap_angle(phi))
                palm_local = local @ rotation(phi)  # object points in the palm's orientation, centre at 0
                offset = self._place(palm_local, a, gtype, face, who, rng)
                if offset is None:
                    book.reject('no hand placement')
                    continue
                o, slides = offset
                c, s = math.cos(phi), math.sin(phi)
                palm = np.array([centre[0] - (c * o[0] - s * o[1]), centre[1] - (s * o[0] + c * o[1]), phi])
                postures = self._arm(palm)
                want = 0 if style.elbow == 'up' else 1
                if postures[want] is None and postures[1 - want] is None:
                    book.reject('arm out of reach or limits')
                    continue
                for p in [k for k in (want, 1 - want) if postures[k] is not None]:
                    q = np.concatenate([postures[p], [a], slides])
                    problem = self._check(obj, q)
                    if problem:
                        book.reject(problem)
                        continue
                    grasp = _Grasp(q, type_name, self.robot.posture(q), float(wrap_angle(phi - radial)))
                    if p == want:
                        return grasp
                    if other is None:
                        other = grasp
                    break
                book.reject('preferred posture out of reach or limits')
            if other is not None:
                return other
        return None

    def _arm(self, palm: np.ndarray) -> list:
        """Arm joints (shoulder, elbow, wrist) of each posture [up, down], or None when not valid."""
        ik = self.robot.arm_ik(palm)
        r = self.robot
        wx = palm[0] - r.palm_offset * math.cos(palm[2])
        wy = palm[1] - r.palm_offset * math.sin(palm[2])
        rho = math.hypot(wx, wy)
        out = []
        for p in range(2):
            arm = np.array([ik.shoulder[p], ik.elbow[p], ik.wrist[p]], dtype=float)
            ok = bool(ik.reachable[p]) and self._reach[0] <= rho <= self._reach[1] \
                and bool(np.all((arm > r.lower[:3] + 1e-6) & (arm < r.upper[:3] - 1e-6))) \
                and abs(arm[1]) > 1e-3
            out.append(arm if ok else None)
        return out

    def _check(self, obj: GraspObject, q: np.ndarray) -> str:
        """'' when the grasp q is valid by FK, else the reason."""
        k = self.robot.fk(q)
        proj = obj.geometry.project(k.tips)
        if float(proj.distance.max()) > 1e-12:
            return 'fingertip off the contour'
        try:
            cs = ContactSet.create(k.tips, obj.geometry.normal_at(k.tips), obj.contour)
        except Exception:  # noqa: BLE001 - contacts too close: not a usable grasp
            return 'contacts coincide'
        if self.robot.violations(q, cs, tuple(range(cs.n)), self.friction, tol=1e-9):
            return 'forward kinematics check failed'
        return ''

    # ------------------------------------------------------------------ hand placement
    def _evaluate(self, geo: ContourGeometry, offsets: np.ndarray, bases: np.ndarray, dirs: np.ndarray,
                  face: int | None, who: str):
        """Close the fingers for each object offset (palm frame); (feasible mask, slides)."""
        m, n = offsets.shape[0], bases.shape[0]
        origins = (bases[None, :, :] - offsets[:, None, :]).reshape(-1, 2)
        d = np.broadcast_to(dirs[None, :, :], (m, n, 2)).reshape(-1, 2)
        dist, edge = geo.ray_cast(origins, d)
        dist = dist.reshape(m, n)
        edge = edge.reshape(m, n)
        ok = np.all(np.isfinite(dist) & (dist >= self._slide_lo) & (dist <= self._slide_hi), axis=1)
        if face is not None:
            if who == 'fingers':
                ok &= np.all(edge[:, 1:] == face, axis=1)
            else:
                ok &= edge[:, 0] == face
        idx = np.nonzero(ok)[0]
        if len(idx):
            inside = geo.contains(origins.reshape(m, n, 2)[idx].reshape(-1, 2)).reshape(-1, n).any(axis=1)
            idx = idx[~inside]
        if len(idx):
            hits = origins.reshape(m, n, 2)[idx] + dist[idx][..., None] * dirs[None]
            normals = geo.normal_at(hits.reshape(-1, 2)).reshape(-1, n, 2)
            fr = np.all(np.sum(dirs[None] * -normals, axis=2) >= self._cos_limit, axis=1)
            gaps = np.linalg.norm(hits[:, :, None, :] - hits[:, None, :, :], axis=3) + np.eye(n)[None] * 1.0
            idx = idx[fr & (gaps.min(axis=(1, 2)) >= _MIN_CONTACT_GAP)]
        if len(idx):
            w = self.robot.palm_half_width
            pa = np.array([0.0, -w])[None, :] - offsets[idx]
            pb = np.array([0.0, w])[None, :] - offsets[idx]
            clear = geo.segment_distance(pa, pb) >= self.clearance
            clear &= ~geo.contains(pa)
            idx = idx[clear]
        mask = np.zeros(m, dtype=bool)
        mask[idx] = True
        return mask, dist

    def _place(self, palm_local: np.ndarray, a: float, gtype: GraspType, face: int | None, who: str,
               rng: np.random.Generator):
        """The operator's hand placement: (object centre in the palm frame, slides) or None."""
        geo = ContourGeometry(palm_local, validate=False)
        bases, dirs = self.robot.finger_lines(a)
        ends = np.vstack([bases, bases + self._slide_hi[:, None] * dirs])
        lo_xy = ends.min(axis=0) - palm_local.max(axis=0)
        hi_xy = ends.max(axis=0) - palm_local.min(axis=0)
        lo_xy[0] = max(lo_xy[0], self.clearance - palm_local[:, 0].min())
        if np.any(hi_xy <= lo_xy):
            return None
        step = self.grid_step
        gx = np.arange(lo_xy[0], hi_xy[0] + 1e-12, step)
        gy = np.arange(lo_xy[1], hi_xy[1] + 1e-12, step)
        grid = np.stack(np.meshgrid(gx, gy, indexing='ij'), axis=-1).reshape(-1, 2)
        vertex = np.zeros((0, 2))
        if gtype.vertex_thumb:
            corners = palm_local[_corners(palm_local)]
            s = np.arange(self._slide_lo[0], self._slide_hi[0] + 1e-12, step / 2.0)
            # thumb tip at a corner v: offset = base - v + s * direction (the corner in palm coordinates)
            vertex = (bases[0][None, None, :] - corners[:, None, :] + s[None, :, None] * dirs[0][None, None, :])
            vertex = vertex.reshape(-1, 2)
        offsets = np.vstack([grid, vertex])
        mask, dist = self._evaluate(geo, offsets, bases, dirs, face, who)
        if not mask.any():
            return None
        feasible = offsets[mask]
        target = feasible.mean(axis=0)
        if self.offset_noise > 0:
            target = target + rng.normal(0.0, self.offset_noise, 2)
        best = int(np.argmin(np.linalg.norm(feasible - target, axis=1)))
        choice = int(np.nonzero(mask)[0][best])
        if choice < grid.shape[0]:  # refine on a finer grid around the choice
            fine = np.arange(-step, step + 1e-12, step / 4.0)
            local_grid = offsets[choice] + np.stack(np.meshgrid(fine, fine, indexing='ij'), axis=-1).reshape(-1, 2)
            fmask, fdist = self._evaluate(geo, local_grid, bases, dirs, face, who)
            if fmask.any():
                cand = local_grid[fmask]
                j = int(np.nonzero(fmask)[0][int(np.argmin(np.linalg.norm(cand - target, axis=1)))])
                return local_grid[j].copy(), fdist[j].copy()
        return offsets[choice].copy(), dist[choice].copy()

    # ------------------------------------------------------------------ the example
    def _example(self, obj: GraspObject, grasp: _Grasp, style: ClassStyle, book: Attempt, example_id: str,
                 stamp: float | None, habit: dict | None = None) -> Example:
        k = self.robot.fk(grasp.q)
        tips = k.tips
        normals = obj.geometry.normal_at(tips)
        com = obj.com
        angles = np.arctan2(tips[:, 1] - com[1], tips[:, 0] - com[0])
        order = np.argsort(angles, kind='stable')  # contact j is the tip of finger order[j]
        inv = np.argsort(order)
        assignment = tuple(int(inv[i]) for i in range(self.robot.n_fingers))
        cs = ContactSet.create(tips[order], normals[order], obj.contour, stamp=stamp,
                               meta={'object_name': obj.name, 'object_class': obj.object_class})
        extra = {
            'grasp_type': grasp.grasp_type,
            'preferred_grasp_type': grasp.grasp_type == style.grasp_types[0],
            'posture': grasp.posture,
            'preferred_posture': grasp.posture == f'elbow_{style.elbow}',
            'rejected_attempts': book.count,
            'rejections': dict(book.rejections),
            'approach_deviation': grasp.approach_deviation,
            'object_pose': [float(v) for v in obj.pose],
            'object_params': {key: v for key, v in obj.params.items() if isinstance(v, (int, float))},
        }
        source = ExampleSource(example_id, obj.name, obj.object_class, '', float(stamp or 0.0))
        if habit is not None:
            cs, source, extra = habit_example(cs, source, extra, habit, self.profile)
        return Example(cs, assignment, self.robot.as_dict(grasp.q), source, extra)


# ---------------------------------------------------------------------------- helpers
def _renamed(obj: GraspObject, name: str) -> GraspObject:
    return GraspObject(name, obj.object_class, obj.contour, obj.pose, dict(obj.params))


def _edge_normal_angles(contour: np.ndarray) -> np.ndarray:
    e = np.roll(contour, -1, axis=0) - contour
    return np.arctan2(-e[:, 0], e[:, 1])  # outward normal (e_y, -e_x) of a CCW contour


def _faces(contour: np.ndarray, kind: str) -> list[tuple[int, float]]:
    """Candidate faces: (edge index, outward normal angle)."""
    e = np.roll(contour, -1, axis=0) - contour
    lengths = np.linalg.norm(e, axis=1)
    hull = convex_hull(contour)
    hull_geo = ContourGeometry(hull, validate=False)
    d0 = hull_geo.project(contour).distance
    on_hull = (d0 < 1e-9) & (np.roll(d0, -1) < 1e-9)
    mid = contour + 0.5 * e
    on_hull &= hull_geo.project(mid).distance < 1e-9
    angles = _edge_normal_angles(contour)
    if kind == 'long':
        sel = on_hull & (lengths >= 0.9 * lengths[on_hull].max()) if on_hull.any() else on_hull
    elif kind == 'hull':
        sel = on_hull & (lengths >= 0.01)
    elif kind in ('concave', 'deepest'):
        sel = ~on_hull & (lengths >= 0.006)
        if kind == 'deepest' and sel.any():
            depth = np.where(sel, hull_geo.project(mid).distance, 0.0)
            sel &= depth >= 0.9 * depth.max()
    else:
        raise InvalidParameterError(f'unknown face kind {kind!r}')
    return [(int(j), float(angles[j])) for j in np.nonzero(sel)[0]]


def _ordered_faces(faces: list[tuple[int, float]], orientation: str, radial: float) -> list[tuple[int, str, float]]:
    """(edge, 'fingers' or 'thumb', palm angle) ordered by how far the palm angle is from radial.

    Fingers on a face with outward normal angle nu need the palm angle nu - pi/2 (they close
    along palm -y); the thumb on it needs nu + pi/2 (it closes along palm +y).
    """
    out = []
    for edge, nu in faces:
        if orientation in ('fingers_on_face', 'either_on_face'):
            out.append((edge, 'fingers', float(wrap_angle(nu - math.pi / 2))))
        if orientation in ('thumb_on_face', 'either_on_face'):
            out.append((edge, 'thumb', float(wrap_angle(nu + math.pi / 2))))
    return sorted(out, key=lambda item: (abs(float(wrap_angle(item[2] - radial))), item[0], item[1]))


def _corners(contour: np.ndarray) -> np.ndarray:
    """Indices of convex corners turning by more than :data:`_CORNER_TURN`."""
    e_in = contour - np.roll(contour, 1, axis=0)
    e_out = np.roll(contour, -1, axis=0) - contour
    turn = np.arctan2(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0], np.sum(e_in * e_out, axis=1))
    return np.nonzero(turn > _CORNER_TURN)[0]
