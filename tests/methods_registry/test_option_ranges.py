"""Every numeric method option has a declared range, and a value outside it is refused by
name before any work (not a traceback from inside a solver, not a meaningless run)."""

from __future__ import annotations

import pytest

from camlidar.errors import InputFormatError
from camlidar.methods.registry import (
    Method,
    in_interval,
    parse_interval,
    registered_methods,
    resolve_config,
)


def _numeric(m: Method) -> dict[str, float]:
    return {k: v for k, v in m.defaults.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}


@pytest.mark.parametrize("name", sorted(registered_methods()))
def test_every_numeric_option_has_a_range_holding_its_default(name: str) -> None:
    m = registered_methods()[name]
    missing = sorted(set(_numeric(m)) - set(m.ranges))
    assert not missing, f"{name}: numeric options without a range: {missing}"
    for key, default in _numeric(m).items():
        assert in_interval(default, parse_interval(m.ranges[key])), (key, default)


@pytest.mark.parametrize("name", sorted(registered_methods()))
def test_values_outside_the_range_are_refused_by_name(name: str) -> None:
    m = registered_methods()[name]
    for key, text in m.ranges.items():
        lo, hi, lo_in, hi_in = parse_interval(text)
        default = m.defaults[key]
        outside = []
        if lo > float("-inf"):
            outside.append(lo - 1 if isinstance(default, int) or lo_in else lo)
        if hi < float("inf"):
            outside.append(hi + 1 if isinstance(default, int) or hi_in else hi)
        for v in outside:
            value = int(v) if isinstance(default, int) else float(v)
            with pytest.raises(InputFormatError, match=f"option '{key}' of '{name}'"):
                resolve_config(m, {key: value})
        # the ends that are in the interval pass
        for end, inside in ((lo, lo_in), (hi, hi_in)):
            if inside and abs(end) < float("inf") and (
                    not isinstance(default, int) or float(end).is_integer()):
                assert resolve_config(m, {key: int(end) if isinstance(default, int)
                                          else float(end)})[key] == end


def test_interval_notation() -> None:
    assert parse_interval("[0, 1)") == (0.0, 1.0, True, False)
    assert parse_interval("(0, inf)") == (0.0, float("inf"), False, False)
    assert in_interval(0, parse_interval("[0, 1)")) and not in_interval(1, parse_interval("[0, 1)"))
    assert not in_interval(True, parse_interval("[0, 1]"))  # a bool is no number here
    for bad in ("0, 1", "[1, 0]", "[a, 1]"):
        with pytest.raises(ValueError):
            parse_interval(bad)
    with pytest.raises(ValueError, match="outside its range"):
        Method("x", "", ("k",), lambda o, c, i: None, {"n": 0},  # type: ignore[arg-type,return-value]
               ranges={"n": "[1, 5]"})


def test_methods_verbose_lists_each_range(capsys: pytest.CaptureFixture[str]) -> None:
    from camlidar.cli.main import main

    assert main(["methods", "-v"]) == 0
    out = capsys.readouterr().out
    assert "ransac_iterations = 400  in [1, 10000]" in out
    assert "bins = 64  in [2, 256]" in out
