"""Every node's parameters: declared from one table, checked by one path at start-up and live.

A node lists its parameters as `ParameterSpec` rows and hands them to `NodeParameters`, which

- declares each with a ``ParameterDescriptor``: the description, ``read_only``, and the range
  (``FloatingPointRange`` / ``IntegerRange``) that rclpy itself enforces;
- registers the node's validation (`ParameterSpec.check`) *before* declaring, so a value given
  at start-up (``-p``, ``--params-file``) goes through exactly the checks a live
  ``ros2 param set`` goes through;
- takes an integer for a float parameter as that float (``ratio:=1``, as ROS users write it),
  on both paths;
- refuses a value given for a parameter the node does not have (a typo in a parameter file is
  otherwise silently ignored by ROS);
- turns a refused start-up value into `ParameterError`: one line naming the parameter and the
  reason, and exit status 1 (`node_runner`).

Live changes of parameters that are not read-only reach the node's ``apply`` callback after they
passed, as ``{name: value}``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from feature_localizer.errors import FeatureLocalizerError

Value = bool | int | float | str | list[str]
#: A rule beyond type and range: returns why ``value`` is refused, or None to accept it.
Check = Callable[[Any], str | None]


class ParameterError(FeatureLocalizerError):
    """A parameter value given at start-up is refused: names the parameter and the reason."""

    def __init__(self, name: str, reason: str) -> None:
        self.name, self.reason = name, reason
        super().__init__(f"parameter '{name}': {reason}")


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a node.

    Attributes
    ----------
    name : str
    default : bool, int, float, str or list of str or float
        Also gives the type (a list is a string array unless ``kind`` says otherwise).
    description : str
    read_only : bool
        Set at start-up only.
    low, high : float, optional
        Inclusive range declared to rclpy (``FloatingPointRange`` or ``IntegerRange``).
    check : callable, optional
        Further rule, see `Check`.
    kind : Parameter.Type, optional
        The type where the default does not tell it (``DOUBLE_ARRAY`` for an empty list).

    """

    name: str
    default: Value
    description: str
    read_only: bool = False
    low: float | None = None
    high: float | None = None
    check: Check | None = None
    kind: Parameter.Type | None = None

    @property
    def type(self) -> Parameter.Type:
        """The parameter's ROS type."""
        if self.kind is not None:
            return self.kind
        if isinstance(self.default, list):
            return Parameter.Type.STRING_ARRAY
        kind: Parameter.Type = Parameter.Type.from_parameter_value(self.default)
        return kind

    def range_text(self) -> str:
        """Say the declared range: ``in [0.0, 1.0]``, ``≥ 0.0`` or ``≤ 5``."""
        if self.low is not None and self.high is not None:
            return f'in [{self.low}, {self.high}]'
        return f'≥ {self.low}' if self.low is not None else f'≤ {self.high}'

    def descriptor(self) -> ParameterDescriptor:
        """Return the descriptor rclpy declares and enforces."""
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                         type=self.type.value)
        if self.low is not None or self.high is not None:
            low = -math.inf if self.low is None else self.low
            high = math.inf if self.high is None else self.high
            if self.type == Parameter.Type.INTEGER:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(max(low, -2**63)), to_value=int(min(high, 2**63 - 1)))]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high))]
        return descriptor


class NodeParameters:
    """The declared parameters of one node (see the module docstring)."""

    def __init__(self, node: Node, specs: Sequence[ParameterSpec],
                 apply: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._node = node
        self.specs = {spec.name: spec for spec in specs}
        self._apply = apply
        node.add_pre_set_parameters_callback(self._coerce_live)
        node.add_on_set_parameters_callback(self._validate)
        self._refusal: str | None = None  # why the callback refused the last value
        overrides = _overrides(node)
        self.values: dict[str, Any] = {}
        for spec in specs:
            if spec.name in overrides:
                overrides[spec.name] = coerced(overrides[spec.name], spec)
            self.values[spec.name] = self._declare(spec)
        unknown = sorted(name for name in overrides if not node.has_parameter(name))
        if unknown:
            raise ParameterError(unknown[0], f'{node.get_name()} has no such parameter; '
                                 f"its parameters: {', '.join(sorted(self.specs))}")
        node.add_post_set_parameters_callback(self._applied)

    def __getitem__(self, name: str) -> Any:
        """Return the current value of one of this node's parameters."""
        return self.values[name]

    def _declare(self, spec: ParameterSpec) -> Any:
        default: Any = spec.default if spec.default != [] else spec.type
        given = _overrides(self._node).get(spec.name)
        shown = repr(given.value) if given is not None else repr(spec.default)
        self._refusal = None
        try:
            value = self._node.declare_parameter(spec.name, default, spec.descriptor()).value
        except InvalidParameterTypeException as err:
            raise ParameterError(spec.name, f'must be a {_type_name(spec.type)}, got {shown}'
                                 ) from err
        except InvalidParameterValueException as err:
            # refused by `check` (its reason), or else by the declared range
            reason = self._refusal or f'must be {spec.range_text()}, got {shown}'
            raise ParameterError(spec.name, reason) from err
        return list(value or []) if spec.type in _ARRAYS else value

    def _coerce_live(self, parameters: list[Parameter]) -> list[Parameter]:
        return [coerced(p, self.specs[p.name]) if p.name in self.specs else p
                for p in parameters]

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            spec = self.specs.get(parameter.name)
            if spec is None or spec.check is None:
                continue
            self._refusal = spec.check(parameter.value)
            if self._refusal is not None:
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} {self._refusal}')
        return SetParametersResult(successful=True)

    def _applied(self, parameters: list[Parameter]) -> None:
        changed = {p.name: (list(p.value) if isinstance(p.value, (list, tuple)) else p.value)
                   for p in parameters if p.name in self.specs}
        self.values.update(changed)
        if changed and self._apply is not None:
            self._apply(changed)


#: Array types, whose values are returned as lists.
_ARRAYS = (Parameter.Type.STRING_ARRAY, Parameter.Type.DOUBLE_ARRAY)


def coerced(parameter: Parameter, spec: ParameterSpec) -> Parameter:
    """Return ``parameter`` with integers turned into floats for a float (array) parameter."""
    if spec.type == Parameter.Type.DOUBLE and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, Parameter.Type.DOUBLE, float(parameter.value))
    if (spec.type == Parameter.Type.DOUBLE_ARRAY
            and parameter.type_ == Parameter.Type.INTEGER_ARRAY):
        return Parameter(parameter.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in parameter.value])
    return parameter


def _overrides(node: Node) -> dict[str, Parameter]:
    """Return the values given to this node at start-up (``-p``, ``--params-file``).

    rclpy keeps them in ``Node._parameter_overrides`` (the same since Foxy) and offers no public
    way to read them before declaring, which `NodeParameters` needs to coerce and check them.
    """
    overrides: dict[str, Parameter] = node._parameter_overrides  # noqa: SLF001
    return overrides


def _type_name(kind: Parameter.Type) -> str:
    return {Parameter.Type.BOOL: 'boolean (true or false)', Parameter.Type.INTEGER: 'integer',
            Parameter.Type.DOUBLE: 'number', Parameter.Type.STRING: 'string',
            Parameter.Type.STRING_ARRAY: "list of strings (e.g. ['/a', '/b'])",
            Parameter.Type.DOUBLE_ARRAY: 'list of numbers (e.g. [0.0, 0.5])'}.get(
                kind, kind.name.lower())


# --- rules shared by several nodes ----------------------------------------------------------

def non_empty(value: Any) -> str | None:
    """Refuse an empty string."""
    return 'must not be empty' if not str(value).strip() else None


def raising(validate: Callable[[Any], object], *errors: type[Exception]) -> Check:
    """Make a `Check` of ``validate``, which raises one of ``errors`` for a value it refuses.

    The exception's message is the reason.
    """
    def check(value: Any) -> str | None:
        try:
            validate(value)
        except errors as err:
            return str(err)
        return None

    return check


def one_of(choices: Iterable[str]) -> Check:
    """Accept only one of ``choices``."""
    allowed = tuple(choices)

    def check(value: Any) -> str | None:
        return None if value in allowed else f"'{value}' is not one of {', '.join(allowed)}"

    return check


def positive(value: Any) -> str | None:
    """Refuse zero, negative and non-finite numbers."""
    return None if math.isfinite(value) and value > 0 else f'must be > 0, got {value}'


def finite(value: Any) -> str | None:
    """Refuse NaN and infinities."""
    return None if math.isfinite(value) else f'must be finite, got {value}'
