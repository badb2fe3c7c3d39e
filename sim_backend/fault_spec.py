"""Faults written as text, for the command line and the daemon's ``--sim`` options.

Syntax: ``KIND [ID] [key=value ...]`` — e.g. ``silent 2 for=1.5``, ``late 3 delay=0.05
packets=1``, ``hardware_error 1 bits=0x20``, ``unplug for=2``, ``brownout voltage=2.0
for=0.05``, ``wrong_model 4 model_number=1060``. ``at=`` is the start [s] relative to ``now``
(default 0), ``for=`` the duration [s]; ``at_packet=`` / ``packets=`` count instruction
packets instead. Kinds are the values of :class:`FaultKind`.
"""

from __future__ import annotations

import shlex

from .faults import Fault, FaultKind

__all__ = ["FaultSpecError", "parse_fault"]

_FLOAT_KEYS = {"delay", "voltage"}
_INT_KEYS = {"count", "bits", "source", "model_number", "firmware", "at_packet", "packets"}


class FaultSpecError(ValueError):
    """A fault description that cannot be understood."""


def parse_fault(text: str, now: float = 0.0, packets_now: int = 0) -> Fault:
    """The :class:`Fault` that ``text`` describes, starting ``at`` seconds after ``now`` [s]
    (or ``at_packet`` packets after packet number ``packets_now``)."""
    words = shlex.split(text)
    kinds = ", ".join(k.value for k in FaultKind)
    if not words:
        raise FaultSpecError(
            f"empty fault; write 'KIND [ID] [key=value ...]' with KIND one of {kinds}"
        )
    try:
        kind = FaultKind(words[0].lower())
    except ValueError:
        raise FaultSpecError(f"unknown fault kind {words[0]!r}; use one of {kinds}") from None
    servo_id: int | None = None
    values: dict[str, object] = {}
    at = 0.0
    duration: float | None = None
    for word in words[1:]:
        if "=" not in word:
            if servo_id is not None:
                raise FaultSpecError(f"{text!r}: a second servo ID {word!r}; give one ID")
            servo_id = _int(word, "servo ID", text)
            continue
        key, _, raw = word.partition("=")
        if key == "at":
            at = _float(raw, key, text)
        elif key == "for":
            duration = _float(raw, key, text)
        elif key in _FLOAT_KEYS:
            values[key] = _float(raw, key, text)
        elif key in _INT_KEYS:
            values[key] = _int(raw, key, text)
        else:
            known = ", ".join(sorted({"at", "for"} | _FLOAT_KEYS | _INT_KEYS))
            raise FaultSpecError(f"{text!r}: unknown key {key!r}; keys are {known}")
    if "at_packet" in values:
        values["at_packet"] = int(values["at_packet"]) + packets_now  # type: ignore[call-overload]
    start = now + at
    until = start + duration if duration is not None else None
    return Fault(kind, servo_id=servo_id, at=start, until=until, **values)  # type: ignore[arg-type]


def _int(raw: str, what: str, text: str) -> int:
    try:
        return int(raw, 0)
    except ValueError:
        raise FaultSpecError(f"{text!r}: {what} must be an integer (got {raw!r})") from None


def _float(raw: str, what: str, text: str) -> float:
    try:
        return float(raw)
    except ValueError:
        raise FaultSpecError(
            f"{text!r}: {what} must be a number in SI units (got {raw!r})"
        ) from None
