"""Descents together (hybrid: greedy; imitate: finite domains followed): the same leaves and answers as one by one."""

import numpy as np
import pytest

from grasp_ik_ros.bench.spatial import assignment_nodes, fk_examples, greedy_leaf, random_contact_sets
from grasp_ik_ros.core import search as solver_module
from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.core.lockstep import branch_level, descend_together
from grasp_ik_ros.core.solver import GraspSolver
from grasp_ik_ros.core.tree import IKTree
from grasp_ik_ros.robots.scara.model import RobotModel
from grasp_ik_ros.robots.urdf.examples import example_robot


def _leaves_both_ways(robot, contacts, friction, targets):
    alone = IKTree(robot.partial_ik(friction), contacts, 20)
    one_by_one = [greedy_leaf(alone, node, t) for node, t in zip(assignment_nodes(alone), targets)]
    together = IKTree(robot.partial_ik(friction), contacts, 20)
    both = descend_together(together, assignment_nodes(together), targets)
    return alone, one_by_one, together, both


def test_numeric_ik_prefetched_descents_reach_the_leaves_of_one_by_one():
    """The Panda's two assignments descended together give the same joint values, bit for bit."""
    robot = example_robot('panda')
    mu = robot.friction
    for contacts, q in random_contact_sets(robot, 2, seed=21, friction=mu):
        targets = [robot.home_vector, q]
        alone, one_by_one, together, both = _leaves_both_ways(robot, contacts, mu, targets)
        assert len(both) == 2 and None not in both
        for a, b in zip(one_by_one, both):
            assert a.assignment == b.assignment and a.prefix == b.prefix
            np.testing.assert_array_equal(alone.solution(a), together.solution(b))
            assert robot.violations(together.solution(b), contacts, b.assignment, mu) == []
        assert together.stats.nodes == alone.stats.nodes


def test_closed_form_descents_together_are_the_plain_greedy_descents():
    """The SCARA's closed form has no prefetch: the descents are made level by level, same leaves."""
    robot = RobotModel.from_urdf()
    rng = np.random.default_rng(3)
    done = 0
    while done < 3:
        q = robot.lower + rng.random(len(robot.joints)) * (robot.upper - robot.lower)
        tips = robot.fingertips(q)
        contacts = ContactSet.create(tips.points, -tips.pressing, frame_id=robot.base_frame)
        targets = [q] * 6
        alone, one_by_one, together, both = _leaves_both_ways(robot, contacts, 0.5, targets)
        if not one_by_one:
            continue
        assert [(a.assignment, a.prefix) for a in one_by_one] == [(b.assignment, b.prefix) for b in both]
        done += 1


@pytest.mark.parametrize('mode', ['hybrid', 'imitate'])
def test_the_solvers_lockstep_pass_does_not_change_its_answers(mode, monkeypatch):
    """The hybrid and imitate searches answer the same with the levels made together first as without."""
    robot = example_robot('panda')
    solver = GraspSolver(robot, fk_examples(robot, 20, seed=5), SolverParams(mode=mode, friction=robot.friction))
    queries = [c for c, _q in random_contact_sets(robot, 2, seed=22, friction=robot.friction)]
    together = [solver.solve(c) for c in queries]
    monkeypatch.setattr(solver_module, 'descend_together', lambda *a, **k: None)
    monkeypatch.setattr(solver_module, 'expand_together', lambda *a, **k: None)
    alone = [solver.solve(c) for c in queries]
    for a, b in zip(together, alone):
        assert a.success and b.success
        assert a.assignment == b.assignment and a.joints == b.joints


def test_the_imitate_beam_keeps_the_children_nearest_the_example_and_no_more():
    """Per level a descent keeps at most ``beam`` children, the least weighted joint distance to its target."""
    robot = example_robot('panda')
    weights = np.linspace(1.0, 2.0, len(robot.joints))
    beam, cut = 3, 0
    for contacts, q in random_contact_sets(robot, 3, seed=21, friction=robot.friction):
        tree = IKTree(robot.partial_ik(robot.friction), contacts, 20)
        for node in assignment_nodes(tree):
            frontier = [(node, 0, 0.0)]
            while frontier:
                every = sum(branch_level(tree, frontier, [q], 8, None, weights), [])
                deeper, leaves = branch_level(tree, frontier, [q], 8, beam, weights)
                kept = deeper + leaves
                assert len(kept) == min(beam, len(every))
                dropped = [c for n, _i, c in every if all(n is not k for k, _j, _c in kept)]
                if dropped:
                    cut += 1
                    assert max(c for _n, _i, c in kept) <= min(dropped)
                # the cost is the path's weighted joint distance to the target
                for n, _i, c in kept:
                    path = np.array(n.prefix)
                    joints = [robot.index(tree.level_joint(lv)) for lv in range(n.level - len(path) + 1, n.level + 1)]
                    assert c == pytest.approx(float(np.sum(weights[joints] * np.abs(path - q[joints]))))
                frontier = deeper
    assert cut  # the seeded contact sets do branch beyond the beam
