"""``grasp-ik solve --ray ADDRESS``: the actors of a Ray cluster answer as the serial run, bit for bit.

One local cluster of 2 CPUs for the module (its start-up costs seconds), started here as a user
starts one; the real command connects to it by its address from its own process.
"""

from __future__ import annotations

import json
import logging

import pytest
from test_cli_batch import BLANK, NOT_JSON, SETS, TWO_CONTACTS, answers_of, solve

from grasp_ik_ros.core.config import SolverParams
from grasp_ik_ros.errors import InvalidParameterError

ray = pytest.importorskip('ray')


@pytest.fixture(scope='module')
def cluster():
    """The address of a local Ray cluster of 2 CPUs, shut down after the module."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def test_ray_actors_answer_as_the_serial_run(cluster, scara):
    _lines, path, reference, _err = scara  # the serial run's answers (test/cli/conftest.py)
    on_ray = solve('--contacts', path.name, '--ray', cluster, '--workers', 2, cwd=path.parent)
    assert on_ray.returncode == 3, on_ray.stderr
    assert answers_of(on_ray.stdout) == reference
    numbers = [json.loads(a)['line'] for a in reference]
    assert numbers == [n for n in range(1, SETS + 1) if n != BLANK]
    by_line = {json.loads(a)['line']: json.loads(a) for a in reference}
    assert 'not valid JSON' in by_line[NOT_JSON]['reason'] and not by_line[TWO_CONTACTS]['success']
    assert f'ray: 2 actors on the Ray cluster {cluster} ready in' in on_ray.stderr
    assert ray.is_initialized() and len(ray.nodes()) == 1  # the command left the cluster running, as it found it


def test_an_actor_that_cannot_load_the_solver_says_why(cluster, tmp_path):
    from grasp_ik_ros.cli.batch import SolverSpec
    from grasp_ik_ros.cli.workers import RayWorkers

    spec = SolverSpec.of(None, None, str(tmp_path / 'no_such_bag'), None, SolverParams())
    with pytest.raises(InvalidParameterError, match='a Ray worker could not load the solver: .*no_such_bag'):
        RayWorkers('auto', 1, spec, 'sets.jsonl', quiet=True)
    assert ray.is_initialized()  # this process's cluster is used and left running
