"""String options as ``str`` enums: the values a field accepts, and its one validation."""

from __future__ import annotations

from enum import Enum
from typing import Any, TypeVar

__all__ = ["ConstraintMode", "ConstraintPreset", "Dynamics", "Option"]

_O = TypeVar("_O", bound="Option")


class Option(str, Enum):
    """Base of the string options: a member equals its value (``Dynamics.LINEAR == "linear"``).

    ``str()`` and ``format()`` give the value, so a member prints as the string it stands for.
    """

    def __str__(self) -> str:
        return str.__str__(self)

    def __format__(self, spec: str) -> str:
        return str.__format__(self, spec)

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """The accepted strings, in definition order."""
        return tuple(member.value for member in cls)

    @classmethod
    def parse(cls: type[_O], value: Any, name: str) -> _O:
        """``value`` as a member; ValueError naming ``name`` and the accepted strings otherwise."""
        try:
            return cls(value)
        except (ValueError, TypeError):
            raise ValueError(f"{name} must be one of {cls.values()}, got {value!r}") from None


class Dynamics(Option):
    """The plant: ``LINEAR`` (the paper's linearized model) or ``NONLINEAR`` (thrust direction)."""

    LINEAR = "linear"
    NONLINEAR = "nonlinear"


class ConstraintPreset(Option):
    """The input box: ``PHYSICAL`` (0 <= f) or ``PAPER`` (the paper's symmetric box)."""

    PHYSICAL = "physical"
    PAPER = "paper"


class ConstraintMode(Option):
    """What a step that breaks eq. 15 does: ``COUNT`` it, ``TERMINATE`` the episode or ``PENALIZE`` it."""

    COUNT = "count"
    TERMINATE = "terminate"
    PENALIZE = "penalize"

    @property
    def code(self) -> int:
        """The integer the compiled kernels receive (0, 1, 2 in definition order)."""
        return tuple(ConstraintMode).index(self)
