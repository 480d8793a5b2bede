"""The named options: one validator, and the command line offers exactly the names the types allow."""

from __future__ import annotations

import argparse

import pytest

from kinretarget.errors import UnknownNameError
from kinretarget.options import BASES, MAPPINGS, SIDES, choice


def test_a_valid_name_comes_back_as_itself() -> None:
    assert choice("side", "left", SIDES) == "left"
    assert choice("mapping", "usm", MAPPINGS) == "usm"
    assert SIDES == ("left", "right") and BASES == ("fixed", "free") and MAPPINGS == ("nusm", "usm")


@pytest.mark.parametrize("value", ["middle", "Left", "", 1, None, ("left",)])
def test_another_value_is_refused_with_the_valid_names(value: object) -> None:
    with pytest.raises(UnknownNameError, match=r"valid sides: 'left', 'right'\. from the test") as info:
        choice("side", value, SIDES, hint="from the test")
    assert info.value.valid == ["left", "right"]
    assert isinstance(info.value, KeyError)  # code that catches a KeyError keeps working


def _choices(parser: argparse.ArgumentParser, command: str, option: str) -> tuple[str, ...]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    action = next(a for a in sub.choices[command]._actions if option in a.option_strings)
    assert action.choices is not None
    return tuple(action.choices)


def test_the_command_line_offers_the_names_of_the_types() -> None:
    from kinretarget.cli import build_parser
    from kinretarget.sim.control import CONTROL_MODES

    parser = build_parser()
    assert _choices(parser, "retarget", "--mapping") == MAPPINGS
    for command in ("retarget", "simulate"):
        # the parser spells the modes out (importing the simulator to build it would cost a second)
        assert _choices(parser, command, "--mode") == CONTROL_MODES
    assert _choices(parser, "language", "--side") == SIDES
    assert _choices(parser, "mimic", "--hand") == SIDES
