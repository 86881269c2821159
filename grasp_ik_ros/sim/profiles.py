"""Habit profiles: a simulated demonstrator's discrete habits as data (issue 22).

A person who teaches a robot by demonstration resolves two discrete choices of every grasp the
way they are used to: the arm's **posture** and the **finger assignment**, which finger goes on
which contact -- seen from the robot, which side of the object the thumb takes. A
:class:`HabitProfile` says which posture and which side a simulated demonstrator prefers, as a
plain function (a *rule*) of things one can observe about the object, and how consistently it
follows that preference. The demonstrators (:class:`~grasp_ik_ros.sim.demonstrator.Demonstrator`,
:class:`~grasp_ik_ros.sim.demonstrator3d.Demonstrator3D`) take one as ``profile=``; without one
they are today's demonstrator, bit for bit (its class styles decide; the profile ``today`` of
each robot in :data:`PROFILES` says the same thing as data).

What a rule can look at (:class:`Observation`, from the object as it lies in the robot's base
frame, :func:`observe`): ``object_class``; ``size`` (m, the object's largest extent: the planar
contour's diameter, a 3-D object's width along its first principal axis); ``elongation`` (its
width across over its largest: the planar contour's smallest width over its diameter, a 3-D
object's width along its second principal axis over the first; 1 = round); ``fill`` (area over
the convex hull's: 1 for a convex contour, less for an L, a T, a notched disc; 1 in 3-D, every
3-D class being convex); ``distance`` (m, of the centre of mass from the base's z axis);
``azimuth`` (rad, of the centre about z, 0 straight ahead); ``height`` (m, the centre's z; 0 on
the SCARA); ``lateral`` (m, the centre's y: > 0 left of the base); ``approach`` (3-D: the approach
being tried, ``top`` / ``side`` / ``oblique``; '' on the SCARA).

Rules (each is frozen data, printable by :func:`describe`): :class:`Const` (a constant habit),
:class:`ByValue` (a table over a named value: the class, the approach), :class:`Split` (a
threshold on a number: below -> one rule or choice, else another). Rules nest.

The choices
-----------

SCARA, posture: ``up`` / ``down``, the elbow (:mod:`grasp_ik_ros.robots.scara.model`).

SCARA, side: where the thumb's contact lies, seen from the base. The planar hand cannot mirror
itself (the thumb closes from the palm's right), so the side is made by the approach: the palm's
reference approach is the radial one (base to object) turned by :data:`PLANAR_SIDES`: ``right``
(0, today's: the thumb on the object's right), ``near`` (-pi/2: the hand comes from the object's
right, the thumb on the side facing the base), ``far`` (+pi/2: the thumb on the far side). There
is no ``left``: the hand would come from beyond the object, out of reach in most places (three
objects in four failed when tried). A radial grasp type approaches along the turned reference; a
face grasp type tries the faces whose palm angle is within 60 degrees of it, nearest first, so
which face the thumb takes (``tee`` against ``tee_mirror``, fingers or thumb on the long face)
follows too; when no grasp type works that way, any face (the fallback). A grasp took the
preferred side when it was found that way with the preferred side (not a deviation, not the
fallback); ``extra['habit']['side_taken']`` is the side nearest its actual palm angle
(:func:`planar_side`), for information (a long face can be 60 degrees off).

3-D, posture (:data:`SPATIAL_POSTURES`): ``home`` starts the arm IK from home with a redundancy
joint on its + side (the Panda's ``panda_joint3+``; the UR5's elbow as at home); ``flipped`` from
the flipped posture (the UR5's elbow) with the redundancy joint on its - side. The posture class
that counts is the label of that seed
(:meth:`~grasp_ik_ros.sim.demonstrator3d.Demonstrator3D.arm_posture`).

3-D, side (:data:`SPATIAL_SIDES`: ``left``, ``right``, ``near``, ``far``, ``above``, ``below``):
the sign of the closing axis puts the thumb's contact on that side of the object seen from the
robot (:func:`spatial_closing`); where the closing axis is within ``acos(SIDE_MIN)`` of square to
that side's axis the next axis decides (near / far: then left; above / below: then far, then
left). The class styles' ``thumb_side`` names the other side (their thumb's contact lies on the
side opposite the one named): a profile without a side rule says the style's, named as it lies.

Consistency (:attr:`HabitProfile.consistency`, in [0.7, 1]): for each object, the posture and the
side are each, independently with probability ``1 - consistency``, replaced by another choice
drawn at random (seeded: the demonstration's own random stream, which a fully consistent profile
does not touch). When that other choice gives no grasp the next one is tried and finally the
preferred; when the preferred posture gives none the demonstrator falls back as it always has
(the other posture, kept aside during the search); a preferred side that gives no grasp is not
replaced (the object is, as today). The examples record in ``extra['habit']`` what the profile
preferred, what the demonstrator intended and what it took.

``with_classes=False``: the examples carry no object class, as ``~/record_example`` records them
(``ExampleSource.object_class`` and ``object_name`` '', no class in the contacts' meta, and no
``extra`` but the habit and the posture, since the grasp type names the class).

:data:`PROFILES` is the family the preference benchmark (:mod:`grasp_ik_ros.bench.preferences`)
runs: per robot family half of them ``held_out=True``, used for nothing but the final report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Union

import numpy as np

from grasp_ik_ros.core.example import ExampleSource
from grasp_ik_ros.core.geometry import convex_hull
from grasp_ik_ros.errors import InvalidParameterError

__all__ = [
    'ByValue',
    'Const',
    'FEATURES',
    'HabitChoice',
    'HabitProfile',
    'Observation',
    'PLANAR_POSTURES',
    'PLANAR_SIDES',
    'PROFILES',
    'SPATIAL_POSTURES',
    'SPATIAL_SIDES',
    'Split',
    'describe',
    'habit_example',
    'observe',
    'opposite',
    'planar_side',
    'profile',
    'profiles_for',
    'spatial_closing',
]

#: SCARA postures (the elbow).
PLANAR_POSTURES = ('up', 'down')
#: SCARA sides: the turn (rad) of the reference approach from the radial direction.
PLANAR_SIDES = {'right': 0.0, 'near': -math.pi / 2, 'far': math.pi / 2}
#: 3-D postures: (start from the flipped posture, the redundancy joint's preferred value, -1..1).
SPATIAL_POSTURES = {'home': (False, 0.4), 'flipped': (True, -0.4)}
#: 3-D sides.
SPATIAL_SIDES = ('left', 'right', 'near', 'far', 'above', 'below')
#: A 3-D side's axis decides when the closing axis' component along it is at least this.
SIDE_MIN = 0.3
#: The observable values a rule may read.
FEATURES = (
    'object_class',
    'size',
    'elongation',
    'fill',
    'distance',
    'azimuth',
    'height',
    'lateral',
    'approach',
)
_TEXT_FEATURES = ('object_class', 'approach')
#: The robots of the family and their kind.
ROBOT_KINDS = {'scara': 'planar', 'panda': 'spatial', 'ur5_allegro': 'spatial'}


# ---------------------------------------------------------------------------- observations
@dataclass(frozen=True)
class Observation:
    """What a habit rule can see of an object (see the module docstring)."""

    object_class: str
    size: float
    elongation: float
    fill: float
    distance: float
    azimuth: float
    height: float
    lateral: float
    approach: str = ''

    def value(self, feature: str):
        """One observed value by name."""
        if feature not in FEATURES:
            raise InvalidParameterError(
                f'unknown observable {feature!r}; known: {", ".join(FEATURES)}'
            )
        return getattr(self, feature)


def observe(obj, approach: str = '') -> Observation:
    """The observation of a planar :class:`~grasp_ik_ros.sim.objects.GraspObject` or 3-D object."""
    com = np.asarray(obj.com, dtype=float)
    x, y = float(com[0]), float(com[1])
    place = {'distance': math.hypot(x, y), 'azimuth': math.atan2(y, x), 'lateral': y}
    if getattr(obj, 'contour', None) is not None:
        contour = np.asarray(obj.contour, dtype=float)
        hull = convex_hull(contour)
        fill = _area(contour) / max(_area(hull), 1e-300)
        return Observation(
            obj.object_class,
            float(obj.diameter),
            float(obj.min_width / obj.diameter),
            float(min(fill, 1.0)),
            height=0.0,
            approach='',
            **place,
        )
    v = np.asarray(obj.shape.vertices, dtype=float)
    centred = v - v.mean(axis=0)
    _w, axes = np.linalg.eigh(centred.T @ centred)
    widths = [float(obj.width(axes[:, k])) for k in (2, 1)]
    return Observation(
        obj.object_class,
        widths[0],
        widths[1] / max(widths[0], 1e-12),
        1.0,
        height=float(com[2]),
        approach=str(approach),
        **place,
    )


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


# ---------------------------------------------------------------------------- rules
Rule = Union['Const', 'ByValue', 'Split', str]


@dataclass(frozen=True)
class Const:
    """A constant habit."""

    choice: str

    def __call__(self, obs: Observation) -> str:
        """The choice."""
        return self.choice


@dataclass(frozen=True)
class ByValue:
    """A table over a text value (``object_class`` or ``approach``): value -> choice or rule.

    Attributes:
        feature: the value looked at.
        table: ``((value, choice or rule), ...)``.
        default: for a value not in the table.
    """

    feature: str
    table: tuple
    default: object

    def __call__(self, obs: Observation) -> str:
        """The choice of the table's entry (or the default)."""
        value = obs.value(self.feature)
        for key, rule in self.table:
            if key == value:
                return _apply(rule, obs)
        return _apply(self.default, obs)


@dataclass(frozen=True)
class Split:
    """A threshold on a number: ``below`` when the value is below ``threshold``, else ``above``."""

    feature: str
    threshold: float
    below: object
    above: object

    def __call__(self, obs: Observation) -> str:
        """The choice on the value's side of the threshold."""
        value = obs.value(self.feature)
        return _apply(self.below if float(value) < self.threshold else self.above, obs)


def _apply(rule, obs: Observation) -> str:
    return rule if isinstance(rule, str) else rule(obs)


def by_class(default, **table) -> ByValue:
    """A class table (``by_class('up', square='down', rectangle='down')``)."""
    return ByValue('object_class', tuple(table.items()), default)


def describe(rule) -> str:
    """A rule in words (one line)."""
    if rule is None:
        return 'as the class styles say'
    if isinstance(rule, str):
        return rule
    if isinstance(rule, Const):
        return f'always {rule.choice}'
    if isinstance(rule, Split):
        unit = {
            'size': ' m',
            'distance': ' m',
            'height': ' m',
            'lateral': ' m',
            'azimuth': ' rad',
        }.get(rule.feature, '')
        return (
            f'{rule.feature} < {rule.threshold:g}{unit}: {_nested(rule.below)}; '
            f'else {_nested(rule.above)}'
        )
    if isinstance(rule, ByValue):
        groups: dict[str, list[str]] = {}
        for key, choice in rule.table:
            groups.setdefault(_nested(choice), []).append(str(key))
        parts = [f'{"/".join(keys)}: {choice}' for choice, keys in groups.items()]
        return f'by {rule.feature} ({"; ".join(parts)}; other: {_nested(rule.default)})'
    raise InvalidParameterError(f'not a habit rule: {rule!r}')


def _nested(rule) -> str:
    text = describe(rule)
    return text if isinstance(rule, (str, Const)) else f'[{text}]'


def _choices_of(rule) -> set[str]:
    if rule is None:
        return set()
    if isinstance(rule, str):
        return {rule}
    if isinstance(rule, Const):
        return {rule.choice}
    if isinstance(rule, Split):
        return _choices_of(rule.below) | _choices_of(rule.above)
    if isinstance(rule, ByValue):
        if rule.feature not in _TEXT_FEATURES:
            raise InvalidParameterError(
                f'ByValue reads a text value ({", ".join(_TEXT_FEATURES)}), not {rule.feature!r}'
            )
        out = _choices_of(rule.default)
        for _key, choice in rule.table:
            out |= _choices_of(choice)
        return out
    raise InvalidParameterError(f'not a habit rule: {rule!r}')


def _features_of(rule) -> set[str]:
    if rule is None or isinstance(rule, (str, Const)):
        return set()
    if isinstance(rule, Split):
        return {rule.feature} | _features_of(rule.below) | _features_of(rule.above)
    out = {rule.feature} | _features_of(rule.default)
    for _key, choice in rule.table:
        out |= _features_of(choice)
    return out


# ---------------------------------------------------------------------------- profiles
@dataclass(frozen=True)
class HabitChoice:
    """One object's habit: what the profile prefers and what the demonstrator will try, in order.

    Attributes:
        posture: the preferred posture (a name of :data:`PLANAR_POSTURES` or
            :data:`SPATIAL_POSTURES`, or ``'style'``: the class style's).
        side: the preferred side (None: the class style's).
        postures: the postures to intend, in order (the first intended; the preferred last).
        sides: the sides to try, in order (the preferred last).
    """

    posture: str | None
    side: str | None
    postures: tuple
    sides: tuple

    @property
    def deviates(self) -> tuple[bool, bool]:
        """(posture, side): whether this object's intended choice is not the preferred one."""
        return len(self.postures) > 1, len(self.sides) > 1


@dataclass(frozen=True)
class HabitProfile:
    """A demonstrator's habits (see the module docstring).

    Attributes:
        name: unique name.
        robot: ``'scara'``, ``'panda'`` or ``'ur5_allegro'``.
        posture: the posture rule (None: the class styles decide, as today).
        side: the side rule (None: the class styles decide).
        consistency: how often the preferred choice is intended, in [0.7, 1].
        with_classes: the examples carry the object class.
        held_out: for the final report only (never used to choose anything).
        note: what the profile is about, in a few words.
    """

    name: str
    robot: str
    posture: object = None
    side: object = None
    consistency: float = 1.0
    with_classes: bool = True
    held_out: bool = False
    note: str = ''
    kind: str = field(default='', compare=False)

    def __post_init__(self) -> None:
        """Check the robot, the choices and the consistency."""
        if self.robot not in ROBOT_KINDS:
            raise InvalidParameterError(
                f'profile {self.name!r}: robot must be one of {", ".join(ROBOT_KINDS)}'
            )
        planar = ROBOT_KINDS[self.robot] == 'planar'
        postures = PLANAR_POSTURES if planar else tuple(SPATIAL_POSTURES)
        sides = tuple(PLANAR_SIDES) if planar else SPATIAL_SIDES
        for what, rule, known in (('posture', self.posture, postures), ('side', self.side, sides)):
            bad = sorted(_choices_of(rule) - set(known))
            if bad:
                raise InvalidParameterError(
                    f'profile {self.name!r}: unknown {what} {bad}; known: {known}'
                )
            unknown = sorted(_features_of(rule) - set(FEATURES))
            if unknown:
                raise InvalidParameterError(
                    f'profile {self.name!r}: unknown observables {unknown}'
                )
        if not 0.7 <= float(self.consistency) <= 1.0:
            raise InvalidParameterError(
                f'profile {self.name!r}: consistency must be in [0.7, 1], got {self.consistency!r}'
            )
        object.__setattr__(self, 'kind', 'planar' if planar else 'spatial')

    @property
    def posture_choices(self) -> tuple[str, ...]:
        """Every posture name of the profile's robot."""
        return PLANAR_POSTURES if self.kind == 'planar' else tuple(SPATIAL_POSTURES)

    @property
    def side_choices(self) -> tuple[str, ...]:
        """Every side name of the profile's robot."""
        return tuple(PLANAR_SIDES) if self.kind == 'planar' else SPATIAL_SIDES

    def preferred(self, obs: Observation) -> tuple[str | None, str | None]:
        """(posture, side) the profile prefers (None where the class style decides)."""
        return (
            None if self.posture is None else _apply(self.posture, obs),
            None if self.side is None else _apply(self.side, obs),
        )

    def draw(self, rng: np.random.Generator) -> tuple[bool, bool]:
        """Whether an object's posture and side deviate from the preference (no draw at 1)."""
        if self.consistency >= 1.0:
            return False, False
        return bool(rng.random() >= self.consistency), bool(rng.random() >= self.consistency)

    def choose(
        self,
        obs: Observation,
        rng: np.random.Generator,
        style_posture: str,
        style_side: str,
        deviates: tuple[bool, bool] | None = None,
    ) -> HabitChoice:
        """The object's :class:`HabitChoice`; draws from ``rng`` only when ``consistency < 1``.

        Args:
            obs: the object's observation.
            rng: the demonstration's random stream.
            style_posture: the class style's posture, where the profile has no posture rule.
            style_side: the class style's side, where the profile has no side rule.
            deviates: the object's :meth:`draw` (None: drawn here).
        """
        posture, side = self.preferred(obs)
        posture = style_posture if posture is None else posture
        side = style_side if side is None else side
        dev_posture, dev_side = self.draw(rng) if deviates is None else deviates
        postures, sides = (posture,), (side,)
        if dev_posture:
            postures = (
                opposite(posture, PLANAR_POSTURES if self.kind == 'planar' else ()),
                posture,
            )
        if dev_side and self.kind == 'planar':
            others = [s for s in PLANAR_SIDES if s != side]
            sides = (*[others[i] for i in rng.permutation(len(others))], side)
        elif dev_side:
            sides = (opposite(side), side)
        return HabitChoice(posture, side, postures, sides)

    def describe(self) -> str:
        """The profile in one line."""
        return (
            f'posture: {describe(self.posture)}; side: {describe(self.side)}; consistency '
            f'{self.consistency:g}{"" if self.with_classes else "; examples without classes"}'
        )


# ---------------------------------------------------------------------------- the sides' geometry
def habit_example(cs, source: ExampleSource, extra: dict, habit: dict, profile: HabitProfile):
    """A profile's example parts: the habit in ``extra``; no class when the profile records none.

    Returns:
        ``(contacts, source, extra)``.
    """
    if profile.with_classes:
        return cs, source, {**extra, 'habit': habit}
    source = ExampleSource(source.id, '', '', source.bag, source.stamp)
    meta = {k: v for k, v in cs.meta.items() if k not in ('object_name', 'object_class')}
    return replace(cs, meta=meta), source, {'posture': extra['posture'], 'habit': habit}


def opposite(choice: str, pair: tuple = ()) -> str:
    """The other choice of a binary one: the other of ``pair``, else ``'!'`` + the choice.

    A 3-D posture ``'!x'`` starts the arm from the other seed than ``x`` (the flip negated, the
    redundancy value too); a 3-D side ``'!x'`` puts the thumb on the side opposite the one ``x``
    gives (the closing axis' sign the other way).
    """
    if len(pair) == 2 and choice in pair:
        return pair[1] if choice == pair[0] else pair[0]
    return choice[1:] if choice.startswith('!') else f'!{choice}'


def planar_side(deviation: float) -> str:
    """The SCARA side (:data:`PLANAR_SIDES`) nearest a palm angle's deviation from radial (rad)."""
    return min(
        PLANAR_SIDES, key=lambda s: abs(math.remainder(deviation - PLANAR_SIDES[s], 2 * math.pi))
    )


def spatial_closing(c: np.ndarray, side: str, radial: np.ndarray, left: np.ndarray) -> np.ndarray:
    """The closing axis signed so that the thumb's contact (on ``-c``) lies on ``side``.

    Args:
        c: (3,) the closing axis, unit.
        side: one of :data:`SPATIAL_SIDES`, or one prefixed by ``'!'`` (the opposite).
        radial: (3,) the horizontal unit from the base towards the object.
        left: (3,) left of it, seen from above.

    Returns:
        ``c`` or ``-c``.
    """
    flip = side.startswith('!')
    up = np.array([0.0, 0.0, 1.0])
    axes = {
        'left': [left],
        'right': [-left],
        'near': [-radial, left],
        'far': [radial, left],
        'above': [up, radial, left],
        'below': [-up, radial, left],
    }[side.lstrip('!')]
    axis = next((vec for vec in axes if abs(float(np.dot(c, vec))) >= SIDE_MIN), axes[-1])
    out = -c if float(np.dot(c, axis)) > 0 else c
    return -out if flip else out


# ---------------------------------------------------------------------------- the family
_ROUND = ('circle', 'ellipse', 'regular_polygon', 'irregular_polygon')
_front_back = Split('azimuth', -1.5, 'up', Split('azimuth', 1.5, 'down', 'up'))

#: The family of simulated demonstrators the preference benchmark runs (thresholds near the medians
#: of the robots' object draws: SCARA size 0.074 m, distance 0.50 m; Panda height 0.42 m, distance
#: 0.60 m, size 0.077 m; UR5 + Allegro distance 0.47 m, height 0.31 m, elongation 0.6). Half of
#: each robot family (SCARA; Panda and UR5 + Allegro) is held out: used for nothing but the final
#: report. Written and committed before any solver ran on a held-out one.
PROFILES: tuple[HabitProfile, ...] = (
    # --- SCARA, design
    HabitProfile(
        'scara_today', 'scara', note='today: class styles (CLASS_STYLES), the thumb on the right'
    ),
    HabitProfile(
        'scara_reach',
        'scara',
        Split('distance', 0.50, 'down', 'up'),
        Const('right'),
        note='place: elbow down near the base, up far from it',
    ),
    HabitProfile(
        'scara_size_side',
        'scara',
        Const('up'),
        Split('size', 0.074, 'near', 'right'),
        note='size: small objects with the thumb towards the base',
    ),
    HabitProfile(
        'scara_form_noclass',
        'scara',
        Split('fill', 0.97, 'down', 'up'),
        Split('elongation', 0.7, 'far', 'right'),
        with_classes=False,
        note='form: concave objects elbow down, elongated ones thumb far; no classes',
    ),
    HabitProfile(
        'scara_mixed_090',
        'scara',
        by_class(
            Split('lateral', 0.0, 'down', 'up'), square='down', rectangle='down', triangle='up'
        ),
        by_class('right', t_shape='near', l_shape='near', notched_disc='far'),
        consistency=0.9,
        note='mixed: class, else the side of the base; 90 %',
    ),
    # --- SCARA, held out
    HabitProfile(
        'scara_side_of_base',
        'scara',
        Split('lateral', 0.0, 'up', 'down'),
        Const('near'),
        held_out=True,
        note='place: elbow up right of the base, down left of it; thumb near',
    ),
    HabitProfile(
        'scara_classes_swapped',
        'scara',
        by_class('up', **dict.fromkeys(_ROUND, 'down'), triangle='down'),
        by_class('right', square='far', rectangle='far', triangle='near'),
        held_out=True,
        note='class: other postures and sides than today',
    ),
    HabitProfile(
        'scara_front_back_noclass',
        'scara',
        _front_back,
        Split('size', 0.07, 'right', 'far'),
        with_classes=False,
        held_out=True,
        note='place: elbow down in front of the base; size: large objects thumb far; no classes',
    ),
    HabitProfile(
        'scara_constant_080',
        'scara',
        Const('up'),
        Const('far'),
        consistency=0.8,
        held_out=True,
        note='constant: elbow up, thumb far; 80 %',
    ),
    HabitProfile(
        'scara_mixed_075',
        'scara',
        Split(
            'size',
            0.074,
            by_class('up', square='down', rectangle='down', t_shape='down'),
            Split('distance', 0.50, 'up', 'down'),
        ),
        Split('distance', 0.47, 'near', 'right'),
        consistency=0.75,
        held_out=True,
        note='mixed: small objects by class, large by distance; thumb near close by; 75 %',
    ),
    # --- Panda, design
    HabitProfile('panda_today', 'panda', note='today: class styles (CLASS_STYLES_3D)'),
    HabitProfile(
        'panda_height',
        'panda',
        Split('height', 0.42, 'flipped', 'home'),
        Const('left'),
        note='place: low objects flipped (panda_joint3-), thumb left',
    ),
    HabitProfile(
        'panda_approach_noclass',
        'panda',
        ByValue('approach', (('top', 'home'),), 'flipped'),
        Split('size', 0.077, 'near', 'right'),
        consistency=0.9,
        with_classes=False,
        note='approach: from the top home, else flipped; size: small thumb near; no classes; 90 %',
    ),
    # --- Panda, held out
    HabitProfile(
        'panda_lateral',
        'panda',
        Split('lateral', 0.0, 'home', 'flipped'),
        Split('distance', 0.60, 'right', 'far'),
        held_out=True,
        note='place: flipped left of the base; thumb far for far objects',
    ),
    HabitProfile(
        'panda_classes',
        'panda',
        by_class('home', box='flipped', prism='flipped', cylinder='flipped'),
        by_class('left', sphere='right', capsule='near', box='right'),
        held_out=True,
        note='class: other postures and sides than today',
    ),
    HabitProfile(
        'panda_constant_noclass_080',
        'panda',
        Const('flipped'),
        Const('left'),
        consistency=0.8,
        with_classes=False,
        held_out=True,
        note='constant: flipped, thumb left; no classes; 80 %',
    ),
    # --- UR5 + Allegro, design
    HabitProfile('ur5_allegro_today', 'ur5_allegro', note='today: class styles (CLASS_STYLES_3D)'),
    HabitProfile(
        'ur5_allegro_distance',
        'ur5_allegro',
        Split('distance', 0.47, 'home', 'flipped'),
        Split('elongation', 0.6, 'right', 'left'),
        note='place: far objects flipped; form: elongated thumb right',
    ),
    # --- UR5 + Allegro, held out
    HabitProfile(
        'ur5_allegro_approach_noclass',
        'ur5_allegro',
        ByValue('approach', (('side', 'flipped'),), 'home'),
        by_class('left', sphere='right', cylinder='right'),
        with_classes=False,
        held_out=True,
        note='approach: from the side flipped; class (unseen in the examples): thumb side',
    ),
    HabitProfile(
        'ur5_allegro_mixed_085',
        'ur5_allegro',
        Split('height', 0.31, 'home', by_class('flipped', box='home')),
        Split('lateral', 0.0, 'left', 'right'),
        consistency=0.85,
        held_out=True,
        note='mixed: high objects flipped but boxes; thumb away from the base side; 85 %',
    ),
)


def profile(name: str) -> HabitProfile:
    """A profile of :data:`PROFILES` by name."""
    for p in PROFILES:
        if p.name == name:
            return p
    raise InvalidParameterError(
        f'no habit profile {name!r}; known: {", ".join(p.name for p in PROFILES)}'
    )


def profiles_for(robot: str, held_out: bool | None = None) -> list[HabitProfile]:
    """The profiles of a robot (``held_out``: only those, or only the design ones; None: all)."""
    return [
        p for p in PROFILES if p.robot == robot and (held_out is None or p.held_out == held_out)
    ]
