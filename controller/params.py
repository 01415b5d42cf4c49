"""The parameter-set concept shared by all controllers: a frozen dataclass that validates itself.

A subclass lists its fields and implements :meth:`Params._checked`, which returns the canonical
value of every field or raises :class:`~controller.errors.ParameterError`. Changing a value always
goes through :meth:`Params.replace`, so an invalid parameter set can never exist.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Self

from controller.errors import ParameterError


@dataclasses.dataclass(frozen=True)
class Params:
    """Base class of the controllers' parameter sets."""

    def __post_init__(self) -> None:
        for name, value in self._checked().items():
            object.__setattr__(self, name, value)

    def _checked(self) -> dict[str, Any]:
        """Every field's validated, canonical value (subclasses override)."""
        return {}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The names of the parameters, in declaration order."""
        return tuple(field.name for field in dataclasses.fields(cls))

    def replace(self, **changes: Any) -> Self:
        """A copy with ``changes`` applied and validated, e.g. ``params.replace(eps_c=0.3)``."""
        self._reject_unknown(changes)
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dictionary (JSON-serialisable after ``.tolist()``)."""
        return {name: getattr(self, name) for name in self.field_names()}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Self:
        """Parameters from a dict such as :meth:`as_dict` wrote; missing keys keep defaults."""
        cls._reject_unknown(values)
        try:
            return cls(**dict(values))
        except TypeError as error:
            raise ParameterError(
                f"cannot build {cls.__name__} from {sorted(values)}: {error}"
            ) from error

    @classmethod
    def _reject_unknown(cls, values: Mapping[str, Any]) -> None:
        unknown = sorted(set(values) - set(cls.field_names()))
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {unknown} for {cls.__name__}; "
                f"valid names are {list(cls.field_names())}"
            )
