"""A tiny name -> object registry whose lookup error lists the valid names (and suggests the closest)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Generic, TypeVar

from sim_env.errors import InvalidArgumentError, UnknownNameError

T = TypeVar("T")


class Registry(Generic[T]):
    """Maps names to registered objects; ``registry[name]`` raises for unknown names.

    Args:
        kind: what the entries are, for messages ("layout", "network").
        error: the exception class raised for an unknown name, with ``UnknownNameError``'s message (another
            package's registry raises its own error type).
    """

    def __init__(self, kind: str, error: type[Exception] = UnknownNameError):
        self.kind = kind
        self.error = error
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> T:
        if name in self._entries:
            raise InvalidArgumentError(f"{self.kind} {name!r} is already registered")
        self._entries[name] = entry
        return entry

    def __getitem__(self, name: str) -> T:
        if not isinstance(name, str) or name not in self._entries:
            unknown = UnknownNameError(self.kind, name, self._entries)
            raise unknown if self.error is UnknownNameError else self.error(str(unknown))
        return self._entries[name]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    @contextmanager
    def replaced(self, name: str, entry: T) -> Iterator[T]:
        """Within the block, ``name`` (registered) maps to ``entry``; the registered one is back afterwards."""
        original = self[name]
        self._entries[name] = entry
        try:
            yield entry
        finally:
            self._entries[name] = original
