"""YAML loading that reads numbers the way ROS 2's parameter parser does.

PyYAML follows YAML 1.1, where ``7.0e8`` and ``1e-12`` are strings; ROS 2's
rcl_yaml_param_parser (and YAML 1.2) read them as doubles.  Every YAML file of the
project is read through :func:`safe_load` so both agree.
"""
from __future__ import annotations

import re

import yaml


class Loader(yaml.SafeLoader):
    pass


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                 |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                 |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def safe_load(stream):
    return yaml.load(stream, Loader=Loader)  # noqa: S506 - Loader derives from SafeLoader


YAMLError = yaml.YAMLError
