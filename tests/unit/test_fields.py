"""anicov.fields: one error type, the same checks in two wordings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from anicov.fields import LITERAL, PROSE, InputError, child, unknown_fields
from anicov.wire import WireError


def error(check, *args, **kwargs) -> InputError:
    with pytest.raises(InputError) as info:
        check(*args, **kwargs)
    return info.value


def test_one_error_type_with_a_kind():
    assert issubclass(InputError, ValueError) and issubclass(WireError, InputError)
    assert InputError("x: bad").kind == "bad_value"
    assert WireError("payload: not msgpack", kind="not_msgpack").kind == "not_msgpack"
    assert error(LITERAL.number, "1", "cmd.vx_m_s").kind == "bad_type"
    assert error(PROSE.number, math.nan, "gain").kind == "not_finite"
    assert error(PROSE.keys, {}, "law", required=("k",)).kind == "missing_field"


@pytest.mark.parametrize("check", [LITERAL, PROSE])
def test_the_checks_are_the_same_in_both_wordings(check):
    assert check.number(3, "x") == 3.0 and type(check.number(np.float32(0.5), "x")) is float
    assert check.integer(np.int64(7), "x") == 7
    assert check.boolean(np.bool_(True), "x") is True
    for bad in (True, "1", None, [1]):
        assert error(check.number, bad, "x").kind == "bad_type"
    for bad in (5.0, True, "5"):
        assert error(check.integer, bad, "x").kind == "bad_type"
    assert error(check.number, 10**400, "x").kind == "not_finite"  # no OverflowError
    assert error(check.integer, -1, "x").kind == "bad_value"
    assert check.integer(-(10**30), "x", minimum=-math.inf, maximum=math.inf) == -(10**30)
    assert error(check.boolean, 1, "x").kind == "bad_type"
    region = check.region([[0, 0], [2, 0], [2, 1], [0, 1]], "q")
    assert region.contains([1.0, 0.5])
    assert str(error(check.region, [[0, 0], [2, 0], [1, 0.1], [2, 2], [0, 2]], "q")) == (
        "q: the polygon is not convex"
    )


def test_literal_wording_shows_python_literals():
    assert str(error(LITERAL.text, "gimbal", "m.kind", choices=("world", "turret"))) == (
        "m.kind: expected one of ['world', 'turret'], got 'gimbal'"
    )
    assert str(error(LITERAL.keys, {"b": 1, "a": 2}, "cfg", optional=("c",))) == (
        "cfg: unknown field(s) ['a', 'b']; allowed: ['c']"
    )
    assert str(error(LITERAL.mapping, [1], "cfg")) == "cfg: expected a map, got list"
    assert str(error(LITERAL.integer, -1, "poses.seq")) == (
        "poses.seq: expected an integer in [0, 9223372036854775807], got -1"
    )
    assert str(error(LITERAL.number, [1, 2], "x")) == "x: expected a number, got [1, 2]"
    assert str(error(LITERAL.text, "a" * 5000, "cmd.law")) == "cmd.law: longer than 4096 characters"


def test_prose_wording_is_for_people():
    assert str(error(PROSE.text, "curved", "cells", choices=("exact", "general"))) == (
        "cells: expected one of 'exact', 'general', got 'curved'"
    )
    assert str(error(PROSE.keys, {"b": 1, "a": 2}, "law", optional=("k",))) == (
        "law.b: unknown field; expected one of k"
    )
    assert str(error(PROSE.mapping, [1], "")) == "input: expected a table/object, got a list of 1"
    assert str(error(PROSE.integer, 0, "max_steps", minimum=1)) == (
        "max_steps: expected an integer >= 1, got 0"
    )
    assert str(error(PROSE.integer, 400, "k", minimum=1, maximum=360)) == (
        "k: expected an integer <= 360, got 400"
    )
    assert str(error(PROSE.number, {"a": 1}, "x")) == "x: expected a number, got a table"
    assert PROSE.text("a" * 5000, "description") == "a" * 5000  # no length limit in files


def test_models_from_tables():
    sensor = PROSE.sensor({"a": 2, "b": 1}, "sensors[0]")
    assert (sensor.a, sensor.b, sensor.c, sensor.theta) == (2.0, 1.0, 1.0, 0.0)
    assert str(error(PROSE.sensor, {"a": 2, "b": 0}, "sensors[0]")) == (
        "sensors[0].b: expected a number > 0, got 0.0"
    )
    assert str(error(PROSE.density, {}, "density")) == (
        "density.kind: required field is missing; expected one of 'uniform', 'gaussian_mixture'"
    )
    mixture = PROSE.density(
        {
            "kind": "gaussian_mixture",
            "base": 0.1,
            "components": [{"weight": 1, "mean": [1, 1], "cov": [[0.2, 0], [0, 0.2]]}],
        }
    )
    assert mixture.base == 0.1 and len(mixture.bumps) == 1


def test_paths_and_unknown_fields():
    assert (child("", "a"), child("a", "b"), child("a", 3)) == ("a", "a.b", "a[3]")
    assert unknown_fields({"z": 1, "a": 2, 3: 4}, ("a",)) == ["z", "3"]
