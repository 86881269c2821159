"""The node's parameter table against core.config (one source of defaults) and config/grasp_ik.yaml."""

from __future__ import annotations

from pathlib import Path

import yaml

from grasp_ik_ros.core.config import SOLVER_SETTINGS, SolverParams
from grasp_ik_ros.resources import default_params_file
from grasp_ik_ros.ros.command import NODE_NAME
from grasp_ik_ros.ros.parameters import Range, parameter_table, solver_params

SHIPPED = yaml.safe_load(Path(default_params_file()).read_text())[NODE_NAME]['ros__parameters']


def test_the_yaml_lists_every_parameter_with_its_default_and_type():
    table = parameter_table()
    assert sorted(SHIPPED) == sorted(row.name for row in table)
    for row in table:
        assert SHIPPED[row.name] == row.default and type(SHIPPED[row.name]) is type(row.default), row.name


def test_the_yaml_solver_rows_are_the_solver_defaults():
    shipped = SolverParams.from_settings({s.name: SHIPPED[s.name] for s in SOLVER_SETTINGS})
    assert shipped == SolverParams()
    assert solver_params(SHIPPED.__getitem__) == SolverParams()


def test_solver_rows_are_made_from_the_settings():
    rows = {row.name: row for row in parameter_table()}
    for setting in SOLVER_SETTINGS:
        row = rows[setting.name]
        assert (row.default, row.description, row.read_only) == (setting.default, setting.description, False)
        if setting.kind is str:
            assert row.constraint == f'one of {", ".join(setting.choices)}'
        else:
            assert row.constraint == Range('int' if setting.kind is int else 'float', setting.lower, setting.upper)


def test_changes_replace_current_values():
    params = solver_params(SHIPPED.__getitem__, {'search_mode': 'full', 'fingertip_tolerance': 1e-5})
    assert params == SolverParams(mode='full', tolerance=1e-5)
