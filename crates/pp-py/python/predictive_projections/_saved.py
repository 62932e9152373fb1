"""What the package's objects share: a Rust value underneath, saved as the library's JSON."""

from __future__ import annotations

from typing import Any, Callable, TypeVar

T = TypeVar("T", bound="JsonBacked")


class JsonBacked:
    """Equality, pickling and ``to_json`` through the Rust value's JSON, which the library
    validates on every load. Subclasses set ``_load`` (the extension's reader)."""

    __slots__ = ()
    _native: Any
    _load: Callable[[str], Any]

    @classmethod
    def _wrap(cls: "type[T]", native: Any) -> T:
        obj = cls.__new__(cls)
        obj._native = native
        return obj

    def to_json(self) -> str:
        """The value as the library's JSON (what ``from_json`` and the Rust crates read)."""
        return self._native.to_json()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, type(self)):
            return NotImplemented
        return self.to_json() == other.to_json()

    __hash__ = None  # type: ignore[assignment]

    def __getstate__(self) -> str:
        return self.to_json()

    def __setstate__(self, state: str) -> None:
        self._native = type(self)._load(state)
