"""Checking hyperparameter values before any work: against the ``__init__`` annotations and ranges.

An estimator's ``__init__`` annotations (``int``, ``float``, ``str``, ``str | float``, ``int | None``)
say which types a value may have; ``param_checks`` on the class adds ranges (``lr > 0``). A value
from the command line or a suite file is checked here, so that ``batch_size=0`` or ``lr='fast'``
is refused in one line naming the parameter instead of failing (or, worse, not failing) in ``fit``.
Parameters without an annotation accept any value (a plugin may not annotate).
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Callable

import numpy as np

SEED_RANGE = (0, 2**32 - 1)  # numpy's and torch's seeds


class InvalidParameter(ValueError):
    """A hyperparameter value of the wrong type or out of its range (the message names it)."""


def positive(value) -> bool:
    return value > 0


def at_least(low):
    def check(value) -> bool:
        return value >= low

    check.__name__ = f"at_least_{low}"
    return check


def in_range(low, high, *, high_open: bool = False):
    def check(value) -> bool:
        return low <= value < high if high_open else low <= value <= high

    return check


def one_of(*choices):
    def check(value) -> bool:
        return value in choices

    return check


#: Checks every estimator gets: name -> (predicate, what the value must be).
COMMON_CHECKS: dict[str, tuple[Callable, str]] = {
    "seed": (in_range(*SEED_RANGE), "a whole number in [0, 2**32)"),
}


def _is_whole(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _allowed(annotation) -> tuple | None:
    """The plain types an annotation allows, or None when it says nothing checkable."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        allowed: list[type] = []
        for part in typing.get_args(annotation):
            kinds = _allowed(part)
            if kinds is None:
                return None
            allowed += kinds
        return tuple(allowed)
    if annotation is type(None) or annotation is None:
        return (type(None),)
    if annotation in (int, float, str, bool):
        return (annotation,)
    return None


def _type_ok(value, allowed: tuple) -> bool:
    for kind in allowed:
        if kind is type(None) and value is None:
            return True
        if kind is bool and isinstance(value, bool):
            return True
        if kind is int and _is_whole(value):
            return True
        if kind is float and _is_number(value):
            return math.isfinite(float(value))
        if kind is str and isinstance(value, str):
            return True
    return False


_NAMES = {int: "a whole number", float: "a finite number", str: "a string", bool: "true or false", type(None): "none"}


def annotations_of(cls) -> dict:
    try:
        hints = typing.get_type_hints(cls.__init__)
    except Exception:  # noqa: BLE001 - an annotation that does not resolve is not checked
        hints = {}
    return {k: v for k, v in hints.items() if k != "return"}


def checks_of(cls) -> dict[str, tuple[Callable, str]]:
    """``COMMON_CHECKS`` and every ``param_checks`` along the class's bases, the subclass's last."""
    checks = dict(COMMON_CHECKS)
    for klass in reversed(cls.__mro__):
        checks.update(klass.__dict__.get("param_checks", {}) or {})
    return checks


def validate(cls, params: dict) -> None:
    """Raise ``InvalidParameter`` for the first value of ``params`` its class would not accept."""
    hints = annotations_of(cls)
    checks = checks_of(cls)
    for name, value in params.items():
        allowed = _allowed(hints[name]) if name in hints else None
        if allowed is not None and not _type_ok(value, allowed):
            want = " or ".join(_NAMES[k] for k in allowed)
            raise InvalidParameter(f"{cls.name or cls.__name__} parameter {name}={value!r}: expected {want}")
        if name in checks and value is not None:
            check, what = checks[name]
            try:
                ok = bool(check(value))
            except TypeError:
                ok = False
            if not ok:
                raise InvalidParameter(f"{cls.name or cls.__name__} parameter {name}={value!r}: must be {what}")
