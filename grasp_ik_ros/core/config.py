"""The solver's configuration: search modes, parameters, their defaults and valid ranges, in one place.

:class:`SolverParams` holds the defaults; :data:`SOLVER_SETTINGS` describes each field once
(the name a ROS parameter and a CLI option use, what it means, its range), and the node's
parameters, the ``grasp-ik`` options and ``config/grasp_ik.yaml`` are all made from these two.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace
from enum import Enum

from grasp_ik_ros.errors import InvalidParameterError

#: Default Coulomb friction coefficient at the contacts.
DEFAULT_FRICTION = 0.5


class SearchMode(str, Enum):
    """How the IK tree is searched (a ``str`` enum: ``SearchMode.HYBRID == 'hybrid'``).

    Attributes:
        IMITATE: the default: the assignments by a cost bound (branch and bound); below each, the
            leaves under the first joint level's values (the robot's batched first_level_leaves) or
            the tree descended (every value of a finite domain, at most IMITATE_BEAM nodes per level,
            ranges greedily), scored against every one of the T examples plus a penalty when their
            posture differs from the one the T examples agree on.
        HEURISTIC: one greedy descent, no backtracking (the paper's).
        HYBRID: every assignment leaf, a greedy descent of the joints below each (the paper's choice).
        FULL: every leaf of the tree against every one of the T examples (the paper's).
    """

    IMITATE = 'imitate'
    HEURISTIC = 'heuristic'
    HYBRID = 'hybrid'
    FULL = 'full'

    @classmethod
    def parse(cls, value: SearchMode | str) -> SearchMode:
        """The mode of a name; InvalidParameterError lists the valid names."""
        try:
            return cls(value)
        except ValueError:
            raise InvalidParameterError(
                f'search mode must be one of {", ".join(m.value for m in cls)}; got {value!r}') from None


@dataclass(frozen=True)
class Setting:
    """One solver parameter as users see it (ROS parameter, CLI option, YAML key).

    Attributes:
        name: the user-facing name (``search_mode``, ``fingertip_tolerance``, ...).
        field: the :class:`SolverParams` field it sets.
        kind: ``int``, ``float`` or ``str``.
        description: what it means.
        lower: smallest valid value (numbers), or None.
        upper: largest valid value (numbers), or None.
        lower_open: True when ``lower`` itself is not valid.
        choices: the valid values of a ``str`` setting.
    """

    name: str
    field: str
    kind: type
    description: str
    lower: float | None = None
    upper: float | None = None
    lower_open: bool = False
    choices: tuple[str, ...] = ()

    @property
    def default(self):
        """The default, from :class:`SolverParams`."""
        value = getattr(SolverParams(), self.field)
        return value.value if isinstance(value, Enum) else value

    def check(self, value) -> None:
        """Raise InvalidParameterError naming the setting when ``value`` is not valid."""
        if self.kind is str:
            if value not in self.choices:
                raise InvalidParameterError(
                    f'{self.name} must be one of {", ".join(self.choices)}; got {value!r}')
            return
        integral = self.kind is int
        ok_type = isinstance(value, numbers.Integral if integral else numbers.Real) and not isinstance(value, bool)
        if not ok_type or (not integral and not math.isfinite(value)):
            what = 'an integer' if integral else 'a finite number'
            raise InvalidParameterError(f'{self.name} must be {what}{self.range_text()}, got {value!r}')
        too_low = self.lower is not None and (value < self.lower or (self.lower_open and value == self.lower))
        too_high = self.upper is not None and value > self.upper
        if too_low or too_high:
            raise InvalidParameterError(f'{self.name} must be{self.range_text()}, got {value!r}')

    def range_text(self) -> str:
        """`` in [lo, hi]`` / `` >= lo`` ... ('' when unbounded)."""
        if self.lower is None and self.upper is None:
            return ''
        if self.upper is None:
            return f' {">" if self.lower_open else ">="} {self.lower:g}'
        if self.lower is None:
            return f' <= {self.upper:g}'
        return f' in {"(" if self.lower_open else "["}{self.lower:g}, {self.upper:g}]'


#: Every solver parameter, in the order the node declares them.
SOLVER_SETTINGS: tuple[Setting, ...] = (
    Setting('search_mode', 'mode', str,
            "Tree search: 'imitate' (the default: assignments by a cost bound, greedy in ranges, the values of "
            "finite sets followed (a beam of nodes per level), leaves scored against every one of the T "
            "examples, posture-aware ranking), or the paper's 'heuristic' (one greedy descent), 'hybrid' (every "
            "assignment, greedy joints) or 'full' (exhaustive).", choices=tuple(m.value for m in SearchMode)),
    Setting('resolution', 'resolution', int, 'R: values per discretized joint range (the paper used 20).', 2, 1000),
    Setting('examples_count', 'examples_count', int, 'T: nearest examples considered (at most the number loaded).',
            1, 1_000_000),
    Setting('alpha', 'alpha', float, 'Weight of the feature distance against the contact distance in d_T (eq. 11).',
            0.0, 1.0),
    Setting('joint_weight', 'joint_weight', float, 'Weight of the joint term in the total cost of a leaf.',
            0.0, 1000.0),
    Setting('decay', 'decay', float, 'Weight ratio between successive joints of the hierarchy in the cost (> 0).',
            0.0, 1.0, lower_open=True),
    Setting('friction', 'friction', float,
            'Friction coefficient mu of the contacts (friction cone half-angle atan(mu)).', 0.0, 10.0),
    Setting('fingertip_tolerance', 'tolerance', float,
            'Largest fingertip-to-contact error (m) accepted when an answer is verified by FK (> 0).',
            0.0, 0.01, lower_open=True),
    Setting('k_best', 'k_best', int, 'How many distinct solutions to return, the best first.', 1, 100),
    Setting('posture_weight', 'posture_weight', float,
            'imitate mode: weight of the discrete-choice term: a leaf pays posture_weight * (1 - P / max P) for '
            'its posture class and for its finger assignment, P the probabilities the preference model learnt '
            'from the examples.', 0.0, 1000.0),
    Setting('refine', 'refine', int,
            "imitate mode: 1 refines the cheapest leaves continuously on the cost (a range's value is not left on "
            'its grid: small changes of the contacts move the answer a little); 0 refines the cheapest alone.', 0, 1),
    Setting('coherence_tolerance', 'coherence_tolerance', float,
            'Coherence for a stream of contact sets (m): when every point of a set is within this distance of the '
            "last one solved (same frame and count, normals within a few degrees), the last answer's assignment "
            'and posture are kept unless another is cheaper by coherence_margin; 0 turns it off.', 0.0, 1.0),
    Setting('coherence_margin', 'coherence_margin', float,
            'Coherence: how much cheaper (in cost) another assignment or posture must be to replace the last '
            "answer's (hysteresis).", 0.0, 1000.0),
)

#: Settings by user-facing name.
SETTINGS_BY_NAME: dict[str, Setting] = {s.name: s for s in SOLVER_SETTINGS}


@dataclass(frozen=True)
class SolverParams:
    """Search parameters, validated when made (InvalidParameterError names the bad field).

    Attributes:
        mode: the :class:`SearchMode` (a name is accepted and converted).
        resolution: R, values per discretized range (>= 2; the paper used 20).
        examples_count: T, nearest examples used (>= 1, at most the database size).
        alpha: weight of the feature distance against the contact distance in d_T, in [0, 1].
        joint_weight: weight of the joint term of the total cost (>= 0).
        decay: weight ratio between successive joints of the hierarchy in the cost, in (0, 1].
        friction: friction coefficient of the contacts (>= 0).
        tolerance: largest fingertip-to-contact error (m) accepted when an answer is verified.
        k_best: how many distinct solutions to return (the best first), >= 1.
        posture_weight: imitate mode: the weight of the discrete-choice term, ``posture_weight (1 - P / max P)``
            for the leaf's posture and for its assignment (:mod:`grasp_ik_ros.core.preferences`).
        refine: imitate mode: 1 refines the cheapest leaves continuously on the cost (:mod:`grasp_ik_ros.core.refine`),
            0 the cheapest alone (a closed form's first range searched around it, or the same refinement).
        coherence_tolerance: a contact set within this distance (m) of the last one solved keeps the last answer's
            choices (:mod:`grasp_ik_ros.core.coherence`); 0 turns coherence off.
        coherence_margin: how much cheaper another choice must be to replace the last answer's.
    """

    mode: SearchMode = SearchMode.IMITATE
    resolution: int = 20
    examples_count: int = 5
    alpha: float = 0.5
    joint_weight: float = 1.0
    decay: float = 0.5
    friction: float = DEFAULT_FRICTION
    tolerance: float = 1e-6
    k_best: int = 1
    posture_weight: float = 1.0
    refine: int = 0
    coherence_tolerance: float = 0.005
    coherence_margin: float = 0.05

    def __post_init__(self) -> None:
        """Convert the mode and check every field against :data:`SOLVER_SETTINGS`."""
        object.__setattr__(self, 'mode', SearchMode.parse(self.mode))
        for setting in SOLVER_SETTINGS:
            if setting.kind is not str:
                setting.check(getattr(self, setting.field))

    def validated(self) -> SolverParams:
        """Self (the fields were checked when it was made)."""
        return self

    def replaced(self, **changes) -> SolverParams:
        """A copy with some fields changed (validated); unknown fields are refused."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise InvalidParameterError(f'unknown solver parameter(s) {unknown}; valid: {sorted(known)}')
        return replace(self, **changes)

    @classmethod
    def from_settings(cls, values: dict) -> SolverParams:
        """Parameters from user-facing names (``search_mode``, ``fingertip_tolerance``, ...)."""
        unknown = sorted(set(values) - set(SETTINGS_BY_NAME))
        if unknown:
            raise InvalidParameterError(f'unknown solver setting(s) {unknown}; valid: {sorted(SETTINGS_BY_NAME)}')
        return cls(**{SETTINGS_BY_NAME[k].field: v for k, v in values.items()})
