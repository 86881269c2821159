"""The SCARA's partial IK for the IK tree: :class:`PlanarHandIK` -> :class:`ContactIK` -> assignment.

The tree (paper Sec. IV-B1) asks, for a finger assignment and the joint values fixed so far
(a prefix of the joint hierarchy), which values of the next joint are valid: one value, a
finite set, or ranges (:class:`~grasp_ik_ros.core.robot.PartialIK`). This answers it in closed
form for the robots of :mod:`~grasp_ik_ros.robots.scara.model`, in three objects:

* :class:`PlanarHandIK` -- per robot and friction coefficient (immutable): the robot's numbers
  (:class:`~.closed_form.HandConstants`), the abduction scan grid, the parallel
  configurations, the friction pre-check's table.
* :class:`ContactIK` -- per contact set (the scratch space of the queries): the contacts per
  assignment, the evaluation caches; it registers assignments, rules out those failing the
  friction pre-check and scans the rest in one batch. Its methods come from the modules of
  one concern each: :mod:`~.closed_form` (batched evaluation), :mod:`~.single_point` (the
  same in plain floats), :mod:`~.branch_scan` (the scans), :mod:`~.extra_fingers` (hands with
  more than three fingers), :mod:`~.parallel` (the sliding families); :mod:`~.diagnosis`
  explains an infeasible contact set.
* :class:`~.assignment.PlanarAssignmentIK` -- per assignment: the joint domains.
"""

from __future__ import annotations

import math
import numbers
from typing import TYPE_CHECKING

import numpy as np

from grasp_ik_ros.core.config import DEFAULT_FRICTION
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.errors import InvalidParameterError
from grasp_ik_ros.robots.scara.assignment import PlanarAssignmentIK, as_assignment
from grasp_ik_ros.robots.scara.branch_scan import BranchScan, abduction_grid
from grasp_ik_ros.robots.scara.closed_form import SPREAD_BRANCHES, BatchEvaluation, HandConstants, compiled_kernel
from grasp_ik_ros.robots.scara.diagnosis import infeasible_reason
from grasp_ik_ros.robots.scara.extra_fingers import ExtraFingerScan
from grasp_ik_ros.robots.scara.feasibility import friction_pairs, friction_possible
from grasp_ik_ros.robots.scara.parallel import ParallelFamilies, parallel_abductions, parallel_lines
from grasp_ik_ros.robots.scara.single_point import PointEvaluation

if TYPE_CHECKING:
    from grasp_ik_ros.robots.scara.model import RobotModel


class PlanarHandIK:
    """Closed-form partial IK of a planar 3R arm with prismatic fingers and one abduction joint.

    Args:
        robot: the robot model.
        friction: Coulomb friction coefficient (friction cone half-angle atan(mu)).

    Attributes:
        robot: the robot model.
        friction: the friction coefficient.
        cos_mu: cosine of the friction cone's half-angle.
        a_lo: lowest abduction.
        a_hi: highest abduction.
        hand: the robot's numbers as the closed form uses them.
        parallel_abductions: abductions where every finger line is parallel.
        parallel_lines: the finger lines there.
        scan_grid: abductions of the first scan of every assignment.
        friction_pairs: the friction pre-check's closing-angle table.
    """

    def __init__(self, robot: RobotModel, friction: float = DEFAULT_FRICTION):
        """Validate the friction and precompute what every contact set shares."""
        if isinstance(friction, (bool, np.bool_)) or not isinstance(friction, numbers.Real) \
                or not math.isfinite(friction) or friction < 0:
            raise InvalidParameterError(f'friction coefficient must be a finite number >= 0, got {friction!r}')
        if robot.n_fingers < 3:
            raise InvalidParameterError('PlanarHandIK needs at least 3 fingers')
        self.robot = robot
        self.friction = float(friction)
        self.cos_mu = 1.0 / math.sqrt(1.0 + self.friction ** 2)
        ja = robot.joints[robot.layout.abduction]
        self.a_lo, self.a_hi = ja.lower, ja.upper
        self.hand = HandConstants(robot)
        self.parallel_abductions = parallel_abductions(robot.fingers, self.a_lo, self.a_hi)
        self.parallel_lines = parallel_lines(robot, self.parallel_abductions)
        self.scan_grid = abduction_grid(self.a_lo, self.a_hi, self.parallel_abductions)
        self.friction_pairs = friction_pairs(self.hand.angle0, self.hand.gain, self.a_lo, self.a_hi,
                                             self.parallel_abductions, self.friction)
        warm_up = compiled_kernel(self, 'warm_up')  # numba's import and its functions now, not in the first solve
        if warm_up is not None:
            warm_up(self)

    def for_contacts(self, contacts: ContactSet, seeds: np.ndarray | None = None) -> ContactIK:
        """Prepare the partial IK of every assignment of one contact set (closed form: no seeds needed)."""
        contacts.require_count(self.robot.n_fingers)
        return ContactIK(self, contacts)

    def for_assignment(self, contacts: ContactSet, assignment) -> PlanarAssignmentIK:
        """Prepare the partial IK of one assignment (``assignment[i]`` = contact of finger i)."""
        return self.for_contacts(contacts).assignment(assignment)


class ContactIK(BatchEvaluation, PointEvaluation, BranchScan, ExtraFingerScan, ParallelFamilies):
    """Partial IK of one contact set for all its assignments.

    The first scan (the branch parameter over its whole range) is batched over all the
    assignments the caller asks about at once, since deciding which assignments are
    kinematically feasible at all needs it for each of them.

    Attributes:
        ik: the robot's partial IK.
        robot: the robot.
        hand: the robot's numbers (``ik.hand``).
        contacts: the contact set.
        contour: its contour (collisions are checked when it is known), or None.
        evaluations: closed-form evaluations made so far (statistics).
    """

    @property
    def lazy_assignments(self) -> bool:
        """Whether the imitate search makes the first assignment's partial IK alone (``SearchContext._imitate``).

        A three-finger hand's: the bound usually leaves the other five undecided, and one assignment's first scan
        costs a third of the six's batched (0.14 against 0.46 ms a contact set); when a second one is searched the
        rest are made in one batch. Not a hand of more fingers (24 or 120 assignments: one by one, 5 fingers took 36
        against 24 ms a solve; not measured with the batch after the first).
        """
        return self.hand.n_fingers <= 3

    #: Every assignment's leaves come batched from ``first_level_leaves`` (no tree is descended): the solver may search
    #: with the unchecked bar first (``SearchContext.unchecked_bar``: the same answers, one check fewer a solve).
    batched_leaves = True

    def __init__(self, ik: PlanarHandIK, contacts: ContactSet):
        """Store the contact set; nothing is computed until asked."""
        self.ik = ik
        self.robot = ik.robot
        self.hand = ik.hand
        self.contacts = contacts
        self.contour = contacts.contour
        self._poly = self.robot.polygon_edges(self.contour) if self.contour is not None else None
        self.evaluations = 0
        self._aik: dict[tuple[int, ...], PlanarAssignmentIK] = {}
        # coordinates are relative to the contacts' centroid (better conditioned sums)
        self._ox, self._oy = (float(v) for v in contacts.points.mean(axis=0))
        # per registered assignment (a row): contacts and normals in finger order, as arrays ...
        self._CX = np.zeros((0, self.hand.n_fingers))
        self._CY = self._NX = self._NY = self._CX
        # ... and as plain floats (cx, cy, nx, ny)
        self._rowc: list[tuple[list, list, list, list]] = []
        self._points: dict[tuple[int, float, int], tuple] = {}  # (row, abduction, root) -> one root's result

    def assignment(self, assignment) -> PlanarAssignmentIK:
        """The partial IK of one assignment (``assignment[i]`` = contact held by finger i)."""
        assignment = as_assignment(assignment, self.contacts.n)
        if assignment not in self._aik:
            self._register([assignment])
        return self._aik[assignment]

    def assignments(self, assignments) -> list[PlanarAssignmentIK]:
        """The partial IKs of several assignments, their first scans batched in one evaluation."""
        assignments = [as_assignment(a, self.contacts.n) for a in assignments]
        new = [a for a in dict.fromkeys(assignments) if a not in self._aik]
        if new:
            self._register(new)
        return [self._aik[a] for a in assignments]

    def infeasible_reason(self) -> str:
        """Why no assignment is feasible: reach, hand span, friction cones, or the rest."""
        return infeasible_reason(self)

    def _register(self, new):
        """Add new assignments as rows, rule out those failing the friction pre-check, scan the rest."""
        base = len(self._aik)
        idx = np.array(new)
        pts, nrm = self.contacts.points, self.contacts.normals
        cx, cy, nx, ny = pts[idx, 0] - self._ox, pts[idx, 1] - self._oy, nrm[idx, 0], nrm[idx, 1]
        if base:
            self._CX = np.vstack([self._CX, cx])
            self._CY = np.vstack([self._CY, cy])
            self._NX = np.vstack([self._NX, nx])
            self._NY = np.vstack([self._NY, ny])
        else:  # the first rows (the same numbers as stacking them under the empty ones)
            self._CX, self._CY, self._NX, self._NY = cx, cy, nx, ny
        self._rowc.extend(zip(cx.tolist(), cy.tolist(), nx.tolist(), ny.tolist()))
        aiks = [PlanarAssignmentIK(self, a, base + i) for i, a in enumerate(new)]
        for a, aik in zip(new, aiks):
            self._aik[a] = aik
        rows = np.array([x.pidx for x in aiks])
        fast = compiled_kernel(None, 'friction_possible')
        if fast is not None:
            cone_ok = fast(self.ik, self._NX[rows], self._NY[rows])
        else:
            cone_ok = friction_possible(self.ik.friction_pairs, self._NX[rows], self._NY[rows])
        for aik, possible in zip(aiks, cone_ok):
            if not possible:
                aik.pruned = True
                aik.spread.intervals = [[] for _ in range(SPREAD_BRANCHES)]
                aik.spread.points = [[] for _ in range(SPREAD_BRANCHES)]
        self._scan_spread([x for x, possible in zip(aiks, cone_ok) if possible])
