"""The error classes of ARTE: one base, one subclass per kind of failure.

Messages name the offending value, cut short (`short_repr`). Bad *sensor data* (NaN points, late IMU samples) is not an
error: it is dropped and counted by the component that receives it.
"""

from __future__ import annotations

import math
import reprlib


class ArteError(Exception):
    """Base class of every error ARTE raises on purpose."""


class InputError(ArteError, ValueError):
    """An argument has the wrong shape, dtype, type or value (a caller's mistake)."""


class ConfigError(ArteError, ValueError):
    """A configuration field is out of range or inconsistent with another."""


class CheckpointError(ArteError):
    """A checkpoint cannot be read: truncated, not ours, from another version, or unsafe."""


class DatasetError(ArteError):
    """A dataset file is missing or does not have the expected format."""


class SimulationError(ArteError):
    """The simulator cannot continue (unknown environment, unstable physics)."""


class DependencyError(ArteError, ImportError):
    """An optional dependency (ROS, Ray, MuJoCo, ...) is missing; the message says what to install."""


SHOWN_CHARS = 80
"""Most characters of a value an error message prints (`short_repr`)."""


class _ShortRepr(reprlib.Repr):
    """reprlib's bounded walk (a few items a level, a few levels), with integers too long for
    `repr` (Python refuses over 4300 digits) shown by their leading digits."""

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() <= 4 * SHOWN_CHARS:  # at most ~96 digits: repr is cheap
            return super().repr_int(x, level)
        dropped = int(x.bit_length() * math.log10(2)) - 30  # keep about 30 leading digits
        lead = str(abs(x) // 10**dropped)
        sign = "-" if x < 0 else ""
        return f"{sign}{lead}… ({len(lead) + dropped} digits)"


_SHORT = _ShortRepr()
_SHORT.maxlevel = 3
_SHORT.maxdict = _SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxset = 8
_SHORT.maxstring = _SHORT.maxother = _SHORT.maxlong = SHOWN_CHARS + 2


def short_repr(value: object, limit: int = SHOWN_CHARS) -> str:
    """`repr(value)` cut to at most `limit` characters, the last an ellipsis when cut.

    What an error message prints of a value it refuses: a value from a file may be huge (a
    megabyte string, a list that YAML aliases expand to millions of items, an integer of
    thousands of digits), and its full repr would bury the message or exhaust memory. The walk
    is bounded (reprlib: a few items of a few levels), so a value is never expanded."""
    try:
        text = _SHORT.repr(value)
    except Exception:  # a broken __repr__ must not hide the error being reported
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 1] + "…"
