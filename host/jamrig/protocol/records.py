"""A run of fixed-size records as it came off the wire: counted at once, unpacked on first read.

The reader thread only needs a SAMPLES frame's length (loss accounting); the records themselves are unpacked by
whoever reads them first, in that thread, and `raw` gives the wire bytes to bulk readers (numpy.frombuffer).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from itertools import starmap
from typing import Any, ClassVar, Generic, Protocol, TypeVar, overload


class WireRecord(Protocol):
    """What a schema struct provides: its struct and size (the generated dataclasses do)."""

    SIZE: ClassVar[int]
    _S: ClassVar[Any]


T = TypeVar("T", bound=WireRecord)


class Records(Sequence[T], Generic[T]):
    """An immutable sequence of `item` records packed back to back in `raw` (a whole number of them)."""

    __slots__ = ("_item", "_items", "raw")

    def __init__(self, item: type[T], raw: bytes) -> None:
        if len(raw) % item.SIZE:
            raise ValueError(f"{len(raw)} bytes is not a whole number of {item.__name__} ({item.SIZE} B)")
        self._item = item
        self.raw = raw
        self._items: tuple[T, ...] | None = None

    def _unpacked(self) -> tuple[T, ...]:
        if self._items is None:
            self._items = tuple(starmap(self._item, self._item._S.iter_unpack(self.raw)))
        return self._items

    def __len__(self) -> int:
        return len(self.raw) // self._item.SIZE

    @overload
    def __getitem__(self, index: int) -> T: ...
    @overload
    def __getitem__(self, index: slice) -> tuple[T, ...]: ...
    def __getitem__(self, index: int | slice) -> T | tuple[T, ...]:
        return self._unpacked()[index]

    def __iter__(self) -> Iterator[T]:
        return iter(self._unpacked())

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Records):
            return self._item is other._item and self.raw == other.raw
        if isinstance(other, tuple):
            return self._unpacked() == other
        return NotImplemented

    def __hash__(self) -> int:  # equal tuples of the (mutable, unhashable) records have no hash to agree with
        return hash((self._item, self.raw))

    def __repr__(self) -> str:
        return repr(self._unpacked())

    def __reduce__(self) -> tuple[type[Records[T]], tuple[type[T], bytes]]:
        return (Records, (self._item, self.raw))

