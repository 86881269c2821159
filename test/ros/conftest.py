"""Fixtures of the in-process node tests: a context of their own, example bags and queries, node factory."""

from __future__ import annotations

import pytest
import rclpy
from node_helpers import examples_and_queries
from rclpy.context import Context
from rclpy.parameter import Parameter

from grasp_ik_ros.ros.node import GraspIKNode

#: The name space of the in-process nodes (no process test uses it).
NAMESPACE = 'inprocess_tests'


@pytest.fixture(scope='module')
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='module')
def data(tmp_path_factory):
    workdir = tmp_path_factory.mktemp('node_inprocess')
    bag, queries, _ = examples_and_queries(workdir, queries=4)
    return {'bag': bag, 'queries': queries, 'workdir': workdir}


@pytest.fixture
def make_node(context):
    nodes = []

    def make(**params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = GraspIKNode(context=context, namespace=NAMESPACE, parameter_overrides=overrides)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.close()
        node.destroy_node()
