"""Attributes that read through to a field of a named record an object holds."""

from __future__ import annotations

__all__ = ["Forward"]


class Forward:
    """A read-only attribute that reads the field of the same name (or ``field``) of the
    record held in the attribute ``via``: ``u_ff = Forward("law")`` makes ``obj.u_ff`` read
    ``obj.law.u_ff``. The compiled laws and stages keep their state in named records
    (``typing.NamedTuple``, updated in place); the Python objects around them show its fields
    under the names their users already read."""

    def __init__(self, via: str, field: str | None = None, doc: str | None = None):
        self.via = via
        self.field = field
        self.__doc__ = doc

    def __set_name__(self, owner, name: str) -> None:
        if self.field is None:
            self.field = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        return getattr(getattr(obj, self.via), self.field)

    def __set__(self, obj, value) -> None:
        raise AttributeError(f"{self.field} is read-only: it is the field {self.field!r} of "
                             f"{self.via!r}, updated in place")
