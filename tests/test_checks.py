"""The argument checks every module uses (sb3_dbc.common.checks): accepted values, refused values, messages."""

import numpy as np
import pytest

from sb3_dbc.common.checks import ArgumentTypeError, check_choice, check_int, check_keys, check_number, close_match_hint


def test_argument_type_error_is_both_a_type_error_and_a_value_error():
    assert issubclass(ArgumentTypeError, TypeError) and issubclass(ArgumentTypeError, ValueError)
    for caught in (TypeError, ValueError):
        with pytest.raises(caught):
            check_int("n", "3")


def test_check_int_accepts_integers_in_range():
    assert check_int("n", 3) == 3
    value = check_int("n", np.int64(4), minimum=1, maximum=4)
    assert value == 4 and type(value) is int
    assert check_int("n", -10) == -10  # no bound


@pytest.mark.parametrize(
    ("value", "error", "message"),
    [
        (True, ArgumentTypeError, r"n must be an integer >= 1, got True \(bool\)"),
        (2.0, ArgumentTypeError, r"n must be an integer >= 1, got 2.0 \(float\)"),
        ("2", ArgumentTypeError, r"n must be an integer >= 1, got '2' \(str\)"),
        (0, ValueError, r"n must be an integer >= 1, got 0"),
    ],
)
def test_check_int_refuses_other_values_naming_them(value, error, message):
    with pytest.raises(error, match=message):
        check_int("n", value, minimum=1)


def test_check_int_messages_name_the_range_and_the_reason():
    with pytest.raises(ValueError, match=r"k must be an integer in \[2, 5\], got 6"):
        check_int("k", 6, minimum=2, maximum=5)
    with pytest.raises(ValueError, match=r"k must be an integer <= 5 \(one per frame\), got 9"):
        check_int("k", 9, maximum=5, why=" (one per frame)")


def test_check_number_accepts_reals_within_the_bounds():
    assert check_number("x", 1) == 1.0 and type(check_number("x", 1)) is float
    assert check_number("x", np.float32(0.5), minimum=0, maximum=1) == 0.5
    assert check_number("x", 0.0, minimum=0) == 0.0  # closed bound


@pytest.mark.parametrize(
    ("kwargs", "value", "error", "message"),
    [
        ({}, "1", ArgumentTypeError, r"x must be a number, got '1' \(str\)"),
        ({}, False, ArgumentTypeError, r"x must be a number, got False \(bool\)"),
        ({}, float("nan"), ValueError, r"x must be a number, got nan"),
        ({"minimum": 0, "low_open": True}, 0.0, ValueError, r"x must be a number > 0, got 0.0"),
        ({"maximum": 1, "high_open": True}, 1, ValueError, r"x must be a number < 1, got 1"),
        ({"minimum": 0, "maximum": 1, "high_open": True}, 2.5, ValueError, r"x must be a number in \[0, 1\), got 2.5"),
    ],
)
def test_check_number_refuses_other_values_naming_them(kwargs, value, error, message):
    with pytest.raises(error, match=message):
        check_number("x", value, **kwargs)


def test_check_choice_lists_the_accepted_values_with_a_close_match_hint():
    assert check_choice("mode", "fast", ("fast", "slow")) == "fast"
    with pytest.raises(ValueError, match=r"Unknown mode 'fsat' \(did you mean 'fast'\?\); accepted: fast, slow"):
        check_choice("mode", "fsat", ("fast", "slow"))
    with pytest.raises(ValueError, match=r"Unknown mode 'zzz'; accepted: fast, slow"):
        check_choice("mode", "zzz", ["fast", "slow"])
    with pytest.raises(ValueError, match=r"Unknown mode \['fast'\]"):  # unhashable against a dict's keys
        check_choice("mode", ["fast"], {"fast": 1})


def test_check_keys_names_unknown_keys_with_hints():
    check_keys("kwargs", {"speed": 1}, ["speed", "size"])
    with pytest.raises(ValueError, match=r"Unknown kwargs \['sped'\] \(did you mean 'speed'\?\); accepted: size, speed"):
        check_keys("kwargs", {"sped": 1}, ["speed", "size"])
    with pytest.raises(ValueError, match="accepted: none"):
        check_keys("kwargs", {"a": 1}, [])
    with pytest.raises(ArgumentTypeError, match=r"kwargs must be a dict, got \[1\] \(list\)"):
        check_keys("kwargs", [1], ["a"])


def test_close_match_hint():
    assert close_match_hint("cheetha", ["cheetah", "walker"]) == " (did you mean 'cheetah'?)"
    assert close_match_hint("xyz", ["cheetah"]) == ""
    assert close_match_hint(3, ["3"]) == ""  # only strings get a hint
