"""The method registry: every calibration method is listed and called the same way.

A method is ``calibrate(observations, config, initial) -> CalibrationResult`` where
``config`` is a plain mapping already checked against the method's ``defaults`` and
``initial`` is an initial guess (a :class:`CalibrationResult`) or ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from camlidar.data.result import CalibrationResult
from camlidar.errors import InputFormatError

__all__ = [
    "Method",
    "Objective",
    "check_ranges",
    "get_method",
    "get_objective",
    "in_interval",
    "option_int",
    "parse_interval",
    "register",
    "register_objective",
    "registered_methods",
    "resolve_config",
]

CalibrateFn = Callable[[Any, Mapping[str, Any], CalibrationResult | None], CalibrationResult]


@dataclass(frozen=True)
class Method:
    """A registered calibration method.

    Attributes:
        name: the name the CLI and result files use (``vtarget``, ``mi`` ...).
        summary: one line for ``camlidar methods``.
        observation_kinds: dataset kinds it calibrates (``io.dataset`` kinds, e.g.
            ``"lrf-target"``).
        calibrate: the solver.
        defaults: every config key with its default; other keys are refused.
        scenario: simulator scenario that ``camlidar demo`` feeds it, or ``None``.
        demo_config: config the demo runs the method with (an initial guess where the method
            needs one, iteration caps), with and without ``--quick``.
        demo_note: one line the demo prints under its table when the simulated scenario is
            known to mislead the method (what it does on real data instead), or ``""``.
        ranges: the interval of every numeric option, in interval notation (``"[0, 1)"``,
            ``"(0, inf)"``, ``"[1, 50]"``): :func:`resolve_config` refuses a value outside
            it before any work, so that a mistyped number is an error naming the option,
            not a traceback from inside a solver or a silently meaningless run. An option
            whose default is None (not set) may have one too, for the numbers it takes.
    """

    name: str
    summary: str
    observation_kinds: tuple[str, ...]
    calibrate: CalibrateFn
    defaults: Mapping[str, Any] = field(default_factory=dict)
    scenario: str | None = None
    demo_config: Mapping[str, Any] = field(default_factory=dict)
    demo_note: str = ""
    ranges: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # programming errors, caught when the method module is imported (and by the tests)
        for key, text in self.ranges.items():
            if key not in self.defaults:
                raise ValueError(f"method {self.name!r}: range for unknown option {key!r}")
            default = self.defaults[key]
            # a None default means "not set"; a value given must then lie in the range
            if default is not None and not in_interval(default, parse_interval(text)):
                raise ValueError(f"method {self.name!r}: default {key}={default!r} outside "
                                 f"its range {text}")


@dataclass(frozen=True)
class Objective:
    """The scalar a method optimises, as a function of one extrinsic (for cost slices).

    Attributes:
        name: what the value is ("mutual information", "whitened laser residual" ...).
        better: ``"higher"`` or ``"lower"``.
        parent, child: the extrinsic ``T_parent_child`` that is varied.
        evaluate: (K, 4, 4) candidate ``T_parent_child`` -> (K,) values; ``inf`` (or ``-inf``
            for a higher-is-better value) where the candidate leaves the data's support.
        note: how the value relates to what the method optimises (unknowns held fixed ...).
    """

    name: str
    better: str
    parent: str
    child: str
    evaluate: Callable[[Any], Any]
    note: str = ""


ObjectiveFn = Callable[[Any, Mapping[str, Any], CalibrationResult], Objective]

_REGISTRY: dict[str, Method] = {}
_OBJECTIVES: dict[str, ObjectiveFn] = {}


def register(method: Method) -> Method:
    """Add a method; names are unique."""
    if method.name in _REGISTRY and _REGISTRY[method.name] is not method:
        raise ValueError(f"method {method.name!r} registered twice")
    _REGISTRY[method.name] = method
    return method


def register_objective(names: tuple[str, ...], fn: ObjectiveFn) -> None:
    """Say how to evaluate the objective of the methods ``names``.

    ``fn(observations, config, result)`` returns the :class:`Objective` around ``result``
    (the data are prepared once, at the result); ``camlidar report`` draws its slices.
    """
    for name in names:
        _OBJECTIVES[name] = fn


def get_objective(name: str) -> ObjectiveFn | None:
    """The objective builder of method ``name``, or None when it has none."""
    from camlidar.methods import load_all

    load_all()
    return _OBJECTIVES.get(name)


def registered_methods() -> dict[str, Method]:
    """All methods, by name, after importing every method module."""
    from camlidar.methods import load_all

    load_all()
    return dict(sorted(_REGISTRY.items()))


def get_method(name: str) -> Method:
    """The method called ``name``, or :class:`InputFormatError` listing the known ones."""
    methods = registered_methods()
    if name not in methods:
        known = ", ".join(methods) or "none"
        raise InputFormatError(f"unknown method {name!r}; registered methods: {known}")
    return methods[name]


def resolve_config(method: Method, given: Mapping[str, Any] | None) -> dict[str, Any]:
    """Defaults overlaid with ``given``; unknown keys and wrong types raise InputFormatError."""
    out = dict(method.defaults)
    for key, value in (given or {}).items():
        if key not in method.defaults:
            known = ", ".join(sorted(method.defaults)) or "none"
            raise InputFormatError(
                f"method {method.name!r} has no option {key!r} (options: {known})"
            )
        default = method.defaults[key]
        if default is not None and not _compatible(default, value):
            raise InputFormatError(
                f"option {key!r} of {method.name!r} must be {type(default).__name__}, "
                f"got {value!r}"
            )
        if isinstance(default, float) and isinstance(value, int):
            value = float(value)
        if isinstance(value, float) and math.isnan(value):
            # a YAML config's .nan passes the type check and then compares false everywhere
            raise InputFormatError(f"option {key!r} of {method.name!r} is NaN")
        if (key in method.ranges and value is not None
                and not in_interval(value, parse_interval(method.ranges[key]))):
            raise InputFormatError(
                f"option {key!r} of {method.name!r}: expected a value in "
                f"{method.ranges[key]}, got {value!r}")
        out[key] = value
    return out


Interval = tuple[float, float, bool, bool]  # lo, hi, lo inclusive, hi inclusive


def parse_interval(text: str) -> Interval:
    """``"[0, 1)"`` -> (0.0, 1.0, True, False); ``inf`` for an open end."""
    t = text.strip()
    lo_s, sep, hi_s = t[1:-1].partition(",")
    if not sep or t[0] not in "[(" or t[-1] not in "])":
        raise ValueError(f"not an interval: {text!r}")
    lo, hi = float(lo_s), float(hi_s)
    if not lo <= hi:
        raise ValueError(f"empty interval: {text!r}")
    return lo, hi, t[0] == "[", t[-1] == "]"


def in_interval(value: Any, interval: Interval) -> bool:
    """Whether a number lies in ``interval`` (a bool or a non-number never does)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    lo, hi, lo_in, hi_in = interval
    v = float(value)
    return (v >= lo if lo_in else v > lo) and (v <= hi if hi_in else v < hi)


def check_ranges(config: Mapping[str, Any], ranges: Mapping[str, str]) -> None:
    """Raise InputFormatError naming the first option of ``config`` outside its range (for
    a config made in code, which :func:`resolve_config` has not seen)."""
    for key, text in ranges.items():
        if (key in config and config[key] is not None
                and not in_interval(config[key], parse_interval(text))):
            raise InputFormatError(f"option {key}: expected a value in {text}, got "
                                   f"{config[key]!r}")


def option_int(config: Mapping[str, Any], key: str, ranges: Mapping[str, str]) -> int:
    """``config[key]`` checked to be an integer (not a bool) in its declared range
    ``ranges[key]`` (a method's ``ranges``, the one place its bounds are written); raises
    InputFormatError naming the option otherwise."""
    v = config[key]
    if (isinstance(v, bool) or not isinstance(v, int)
            or not in_interval(v, parse_interval(ranges[key]))):
        raise InputFormatError(f"option {key}: expected an integer in {ranges[key]}, got {v!r}")
    return int(v)


def _compatible(default: Any, value: Any) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, (list, tuple)):
        return isinstance(value, (list, tuple))
    return isinstance(value, type(default))
