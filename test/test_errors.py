"""Every error class of the package is a GraspIKError (one hierarchy, one except clause for callers)."""

import importlib
import inspect
import pkgutil

import grasp_ik_ros
from grasp_ik_ros.errors import GraspIKError


def test_every_exception_class_of_the_package_derives_from_grasp_ik_error():
    found = []
    for info in pkgutil.walk_packages(grasp_ik_ros.__path__, 'grasp_ik_ros.'):
        module = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == info.name and issubclass(cls, BaseException):
                found.append(cls)
    assert len(found) >= 8
    strays = [f'{c.__module__}.{c.__name__}' for c in found if not issubclass(c, GraspIKError)]
    assert not strays, strays
