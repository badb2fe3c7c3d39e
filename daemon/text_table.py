"""Plain-text tables whose columns are as wide as their widest cell (a hand's
``thumb_abduction`` as well as a lamp's ``head``), for the daemon's and motionctl's output."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["format_table"]


def format_table(
    rows: Sequence[Sequence[str]], right: Sequence[bool] = (), gap: str = "  "
) -> list[str]:
    """The lines of a table: the first row is the header; every column is padded to its widest
    cell and separated by ``gap``, so that no two cells ever touch.

    Args:
        rows: the header, then the rows (all the same length).
        right: per column, True to align right (numbers); missing columns align left.
        gap: what separates two columns.
    """
    if not rows:
        return []
    n = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != n:
            raise ValueError(f"table row {i} has {len(row)} cells, the header {n}")
    widths = [max(len(row[c]) for row in rows) for c in range(n)]
    lines = []
    for row in rows:
        cells = [
            cell.rjust(w) if c < len(right) and right[c] else cell.ljust(w)
            for c, (cell, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append(gap.join(cells).rstrip())
    return lines
