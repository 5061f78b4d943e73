"""One status convention for every solver and check (after optimistix's ``RESULTS``).

Every batched solver or check returns an integer status per lane. Its codes are the members of
one enumeration of this module's two kinds:

* :class:`Status` (an :class:`enum.IntEnum`) for outcomes that exclude each other: each member
  carries its ``message``; the class names which codes count as success in ``OK`` and answers
  ``Cls.ok(code)`` (NumPy or JAX arrays, inside ``jit`` too).
* :class:`StatusFlags` (an :class:`enum.IntFlag`) for reasons that can hold together (a grasp
  can both collide and miss the surface): 0 is success, ``Cls.ok(code)`` is ``code == 0`` and
  ``Cls.describe(code)`` joins the messages of the set bits.

Members are plain integers, so they compare with and broadcast into arrays as the integer codes
stored in result files always did. A leaf: imports nothing from the package.
"""

from __future__ import annotations

import enum

__all__ = ["Status", "StatusFlags"]


def _isin(code, values):
    """code ∈ values elementwise, for NumPy or JAX arrays and Python integers."""
    out = None
    for v in values:
        hit = code == int(v)
        out = hit if out is None else out | hit
    return out


class Status(enum.IntEnum):
    """Base class of exclusive status codes: ``NAME = value, "message"``.

    Subclasses set ``OK`` (a tuple of the member values that mean success) after the members:
    ``OK = enum.nonmember((0,))``.
    """

    def __new__(cls, value: int, message: str = ""):
        obj = int.__new__(cls, value)
        obj._value_ = value
        obj.message = message
        return obj

    @classmethod
    def ok(cls, code):
        """True where ``code`` is one of the success codes ``cls.OK`` (NumPy, JAX or int)."""
        return _isin(code, cls.OK)

    @classmethod
    def describe(cls, code: int) -> str:
        """The member's name and message, e.g. ``"converged (…)"``."""
        m = cls(int(code))
        return f"{m.name.lower()} ({m.message})" if m.message else m.name.lower()

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Lower-case member names in code order (the keys of summary tables)."""
        return tuple(m.name.lower() for m in sorted(cls, key=int))


class StatusFlags(enum.IntFlag):
    """Base class of bit-flag status codes (0 = success); messages in ``MESSAGES``.

    Subclasses set ``MESSAGES = enum.nonmember({NAME: message, …})`` beside the members.
    """

    @classmethod
    def ok(cls, code):
        """True where no flag is set (NumPy, JAX or int)."""
        return code == 0

    @property
    def message(self) -> str:
        return type(self).MESSAGES.get(self.name, "")

    @classmethod
    def describe(cls, code: int) -> str:
        """Names of the set flags joined by ``|``, e.g. ``"FINGER_FINGER|TIP_GAP"``, or ``"OK"``."""
        code = int(code)
        names = [m.name for m in cls if m.value and code & m.value]
        return "|".join(names) if names else "OK"
