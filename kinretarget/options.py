"""The named options of kinretarget's public calls, as ``Literal`` types, and their one validator.

An option is a small closed set of names (an arm's side, a robot's base, a grid mapping). Its type is a
``Literal`` so that a type checker catches a misspelt name in the caller's code; :func:`choice` checks a
value that arrives at run time (a file, the command line, an untyped caller) once, at the edge, and raises
:class:`~kinretarget.errors.UnknownNameError` listing the valid names. Code behind the edge trusts the type.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal, TypeVar, get_args

from kinretarget.errors import UnknownNameError

__all__ = ["BASES", "BODIES", "MAPPINGS", "SIDES", "Base", "Body", "MappingName", "Side", "choice"]

#: An arm's side.
Side = Literal["left", "right"]
#: A robot's base: bolted to the world, or a free-flyer root joint.
Base = Literal["fixed", "free"]
#: A grid mapping (seed 003 §4): non-uniform (``"nusm"``, the default) or uniform scale mapping.
MappingName = Literal["nusm", "usm"]
#: What a retargeting moves: the two arms (the rest at the neutral posture) or the whole body.
Body = Literal["arms", "whole"]

SIDES: tuple[Side, ...] = get_args(Side)
BASES: tuple[Base, ...] = get_args(Base)
MAPPINGS: tuple[MappingName, ...] = get_args(MappingName)
BODIES: tuple[Body, ...] = get_args(Body)

_T = TypeVar("_T", bound=str)


def choice(kind: str, value: object, valid: Iterable[_T], hint: str = "") -> _T:
    """``value`` if it is one of ``valid``, typed as the option.

    Args:
        kind: what the option is, for the message (``"side"``, ``"mapping"``).
        value: the value to check (any type: a non-string is refused too).
        valid: the option's names (``SIDES``, ``MAPPINGS``, ...).
        hint: appended to the message (where the value came from, how to fix it).

    Raises:
        UnknownNameError: ``value`` is not one of ``valid``; the message lists them.
    """
    names = tuple(valid)
    for name in names:
        if isinstance(value, str) and value == name:
            return name
    raise UnknownNameError(kind, repr(value) if not isinstance(value, str) else value, names, hint)
