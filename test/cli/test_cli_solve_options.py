"""``grasp-ik solve`` options: one per solver setting, with the solver's defaults."""

from __future__ import annotations

import pytest

from grasp_ik_ros.cli.main import build_parser
from grasp_ik_ros.core.config import SOLVER_SETTINGS, SearchMode, SolverParams
from grasp_ik_ros.errors import InvalidParameterError


def _params(*options: str) -> SolverParams:
    args = build_parser().parse_args(['solve', '--contacts', 'c.json', *options])
    return SolverParams.from_settings({s.name: getattr(args, s.name) for s in SOLVER_SETTINGS})


def test_defaults_are_the_solver_defaults():
    assert _params() == SolverParams()


def test_every_setting_is_an_option_and_the_short_names_stay():
    assert _params('--search', 'full', '-R', '8', '-T', '3', '--k-best', '2', '--decay', '0.25') == SolverParams(
        mode=SearchMode.FULL, resolution=8, examples_count=3, k_best=2, decay=0.25)
    assert _params('--search-mode', 'heuristic', '--fingertip-tolerance', '1e-5').tolerance == 1e-5


def test_out_of_range_values_are_refused_by_the_solver_configuration():
    with pytest.raises(InvalidParameterError, match='alpha'):
        _params('--alpha', '2')
    with pytest.raises(SystemExit):
        _params('--search', 'fast')
