"""Stable answers (issue 24 item 1): the imitate mode's winner refined off its grid, coherent solves that skip work."""

from __future__ import annotations

import numpy as np
import pytest

from grasp_ik_ros.bags.solver import load_solver
from grasp_ik_ros.core import search
from grasp_ik_ros.core.coherence import Coherence
from grasp_ik_ros.core.contacts import ContactSet
from grasp_ik_ros.sim.random_grasps import random_grasp


@pytest.fixture(scope='module')
def solver():
    s, _ = load_solver()
    s.prepare()
    return s


def grasp(solver, seed):
    return random_grasp(solver.robot, np.random.default_rng(seed))[1]


def moved(c: ContactSet, shift: np.ndarray) -> ContactSet:
    pts = c.points + shift
    return ContactSet.create(pts, c.normals, com=pts.mean(axis=0), frame_id=c.frame_id)


def test_the_winner_is_searched_off_its_grid_value_and_costs_no_more(solver, monkeypatch):
    refined = [solver.solve(grasp(solver, seed)) for seed in range(8)]
    monkeypatch.setattr(search.SearchContext, '_winner', lambda self, cands: [])
    grid = [solver.solve(grasp(solver, seed)) for seed in range(8)]
    assert all(r.success and g.success for r, g in zip(refined, grid))
    assert all(r.max_error <= solver.params.tolerance for r in refined)
    assert all(r.cost <= g.cost * (1 + 1e-12) for r, g in zip(refined, grid))
    assert sum(r.cost < g.cost * (1 - 1e-9) for r, g in zip(refined, grid)) >= 2, 'some answers leave the grid'


@pytest.mark.parametrize('seed', [5, 6])
def test_small_moves_of_the_contacts_move_the_answer_a_little(solver, monkeypatch, seed):
    """Ten steps of 0.05 mm: the grid's answer jumps by a grid step of the range, the refined one follows."""
    c = grasp(solver, seed)
    d = np.random.default_rng(100 + seed).normal(size=c.points.shape)
    sets = [moved(c, k * 5e-5 * d / np.linalg.norm(d, axis=1, keepdims=True)) for k in range(11)]

    def steps():
        rs = [solver.solve(x) for x in sets]
        assert all(r.success for r in rs)
        assert len({(r.assignment, solver.robot.posture(r.positions)) for r in rs}) == 1
        return float(np.max(np.abs(np.diff(np.array([r.positions for r in rs]), axis=0))))

    refined = steps()
    monkeypatch.setattr(search.SearchContext, '_winner', lambda self, cands: [])
    grid = steps()
    assert refined <= 0.25 * grid
    assert refined <= 0.1 * 0.05, 'a tenth of the stability tolerance (0.05 rad) for a move of a tenth of the noise'


def test_a_coherent_solve_searches_less_than_a_fresh_one_and_keeps_the_choice(solver):
    rng = np.random.default_rng(3)
    base = grasp(solver, 3)
    tracker = Coherence(solver)
    tracker.solve(base)
    for _ in range(5):
        v = rng.normal(size=base.points.shape)
        c = moved(base, 5e-4 * v / np.linalg.norm(v, axis=1, keepdims=True))
        coherent, fresh = tracker.solve(c), solver.solve(c)
        assert coherent.coherence == 'kept' and coherent.max_error <= solver.params.tolerance
        assert coherent.stats['assignments_checked'] <= fresh.stats['assignments_checked']
        assert coherent.stats['nodes_per_level'][-1] < fresh.stats['nodes_per_level'][-1]


def test_leaf_cost_is_the_answers_cost(solver):
    for seed in (1, 2):
        c = grasp(solver, seed)
        res = solver.solve(c)
        assert solver.leaf_cost(c, res.assignment, res.positions) == pytest.approx(res.cost, rel=1e-12)
