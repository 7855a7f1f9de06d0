"""ROS parameters without rclpy: how a value is spelled after ``-p``, and a bad one's error.

The commands, :mod:`nao_gpdm.launch` and the tests pass node parameters on the
command line with :func:`ros_args`; the nodes' ROS-free cores
(:mod:`nao_gpdm.streaming`, :mod:`nao_gpdm.bag.playback`) check the values they
are given and raise :class:`NodeParameterError`.
"""

from __future__ import annotations

from typing import Any

from nao_gpdm.exceptions import ParameterError
from nao_gpdm.validation import check_int

__all__ = ["NodeParameterError", "check_at_least", "ros_args", "yaml_parameter"]


class NodeParameterError(ParameterError):
    """A node parameter with a bad value; ``field`` is the parameter's name.

    Reads ``"horizon must be >= 1, got 0"``: the name as the user typed it after
    ``-p``, then what is wrong, which is how the nodes have always logged it.
    """

    def __str__(self) -> str:
        return f"{self.field} {self.reason}"


def check_at_least(name: str, value: Any, minimum: int) -> int:
    """``value`` as an ``int`` that is at least ``minimum``.

    :func:`nao_gpdm.validation.check_int` with the nodes' wording for the bound
    (``qos_depth must be >= 1, got 0``), which users and tests know.

    Raises:
        NodeParameterError: not an integer, or below ``minimum``.
    """
    value = check_int(name, value, error=NodeParameterError)
    if value < minimum:
        raise NodeParameterError(name, f"must be >= {minimum}, got {value}")
    return value


def yaml_parameter(name: str, value: Any) -> list[str]:
    """``-p name:=value`` with the value spelled so rcl's YAML parser keeps its type.

    Raises:
        TypeError: ``value`` is not a bool, number, string or a list of them.
    """
    return ["-p", f"{name}:={_yaml(value)}"]


def ros_args(**parameters: object) -> list[str]:
    """``--ros-args -p name:=value ...`` with values written as YAML.

    Raises:
        TypeError: a value cannot be a ROS parameter (see :func:`yaml_parameter`).
    """
    argv = ["--ros-args"]
    for name, value in parameters.items():
        argv += yaml_parameter(name, value)
    return argv


def _yaml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_yaml(item) for item in value) + "]"
    if isinstance(value, str):
        # Quoted, so "123" or "true" stay strings.
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (int, float)):
        return repr(value)
    raise TypeError(f"cannot pass {type(value).__name__} as a ROS parameter")
