"""The one Markdown table writer (matrix-report, study, hard-cases, validate)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

__all__ = ["markdown_table"]


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """A GitHub Markdown table as lines: the header, the |---| rule, one line per row.

    Cells are written as given (already formatted, no '|' inside); every row should have as
    many cells as the header."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines
