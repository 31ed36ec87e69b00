"""Workarounds for three behaviours of rclpy's parameter handling (rclpy 7.x, ROS 2 Jazzy).

Kept apart from the nodes so each says which upstream behaviour it works around and can
be deleted when upstream changes:

1. ``rclpy/parameter_service.py`` ``_set_parameters_callback`` and
   ``_set_parameters_atomically_callback`` convert each request parameter with
   ``Parameter.from_parameter_msg``, whose ``Parameter.Type(value=msg.value.type)``
   raises ValueError for a type code outside rcl_interfaces/msg/ParameterType. The
   exception leaves the service callback, and the executor re-raises it out of
   ``spin()``: one malformed request ends the node. :func:`guard_parameter_services`
   refuses such a parameter with a reason instead.
2. ``Node._check_undeclared_parameters`` builds ``ParameterNotDeclaredException`` from a
   generator that ``any()`` has already consumed, so the exception lists no names.
3. ``Node._apply_descriptors`` refuses a value of the wrong type with the reason
   "Wrong parameter type, expected ... got ...", which does not name the parameter
   (the range check's reason does).

:class:`NamedParameterReasons` fixes 2 and 3 for ``Node.set_parameters`` and
``set_parameters_atomically`` (the parameter services call the latter).
"""

from __future__ import annotations

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter

_PARAMETER_TYPES = frozenset(t.value for t in Parameter.Type)


def _type_error(msg):
    """Reason to refuse an rcl_interfaces/Parameter message of an unknown type code, else None."""
    if msg.value.type in _PARAMETER_TYPES:
        return None
    return (
        f"{msg.name}: unknown parameter type code {msg.value.type} "
        f"(rcl_interfaces/msg/ParameterType)"
    )


def guard_parameter_services(node: Node) -> None:
    """Make the set_parameters services answer malformed requests instead of raising (1. above).

    Wraps the callbacks of rclpy's ``~/set_parameters`` and ``~/set_parameters_atomically``
    services: a parameter with an unknown type code is refused with a reason naming it
    (per parameter for set_parameters; the whole request for the atomic service).
    """

    def per_parameter(callback):
        def guarded(request, response):
            reasons = [_type_error(p) for p in request.parameters]
            if not any(reasons):
                return callback(request, response)
            pairs = zip(request.parameters, reasons, strict=True)
            valid = SetParameters.Request(parameters=[p for p, r in pairs if r is None])
            results = iter(callback(valid, SetParameters.Response()).results)
            response.results = [
                SetParametersResult(successful=False, reason=r) if r else next(results)
                for r in reasons
            ]
            return response

        return guarded

    def atomic(callback):
        def guarded(request, response):
            reason = next(filter(None, map(_type_error, request.parameters)), None)
            if reason is None:
                return callback(request, response)
            response.result = SetParametersResult(successful=False, reason=reason)
            return response

        return guarded

    for service in node.services:
        if service.srv_type is SetParameters:
            service.callback = per_parameter(service.callback)
        elif service.srv_type is SetParametersAtomically:
            service.callback = atomic(service.callback)


class NamedParameterReasons:
    """Node mixin: each rejection of set_parameters(_atomically) names its parameter (2. and 3.).

    Put it before ``Node`` in the bases: ``class MyNode(NamedParameterReasons, Node)``.
    """

    def set_parameters(self, parameter_list):
        """Node.set_parameters, with every rejection reason naming its parameter."""
        self._check_declared(parameter_list)
        results = super().set_parameters(parameter_list)
        return [self._name_in_reason([p], r) for p, r in zip(parameter_list, results, strict=True)]

    def set_parameters_atomically(self, parameter_list):
        """Node.set_parameters_atomically (also behind the services), the reason naming it."""
        self._check_declared(parameter_list)
        result = super().set_parameters_atomically(parameter_list)
        return self._name_in_reason(parameter_list, result)

    def _check_declared(self, parameter_list) -> None:
        undeclared = [p.name for p in parameter_list if not self.has_parameter(p.name)]
        if undeclared:
            raise ParameterNotDeclaredException(undeclared)

    def _name_in_reason(self, parameter_list, result: SetParametersResult) -> SetParametersResult:
        if result.successful or any(p.name in result.reason for p in parameter_list):
            return result
        for p in parameter_list:
            if p.type_ != self.get_parameter(p.name).type_:
                result.reason = f"{p.name}: {result.reason} (value {p.value!r})"
                break
        return result
