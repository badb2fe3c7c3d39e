"""What a servo puts on the wire in answer to one instruction packet."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Reply"]


@dataclass(frozen=True)
class Reply:
    """One transmission from a servo.

    Attributes:
        servo_id: The sender's ID (0xFE for the one packet of a Fast Sync/Bulk Read).
        data: The bytes, as sent.
        gap: Idle line time before its first byte [s], counted from the end of the previous
            transmission (the instruction packet for the first reply): the Return Delay Time.
        kind: ``"status"`` or ``"fast_part"`` (a section of a Fast Sync/Bulk Read packet).
    """

    servo_id: int
    data: bytes
    gap: float
    kind: str = "status"
