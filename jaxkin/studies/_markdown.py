"""Markdown formatting shared by the generated tables (:mod:`jaxkin.studies.tables`)."""

from __future__ import annotations


def fmt_ns(ns: float) -> str:
    """A per-item time [ns] with 3 significant digits and thousands separators."""
    if ns >= 100:
        return f"{ns:,.0f}"
    return f"{ns:.1f}" if ns >= 10 else f"{ns:.2f}"


def fmt_ms(ms: float) -> str:
    """A time [ms] with about 3 significant digits."""
    if ms >= 100:
        return f"{ms:,.0f}"
    return f"{ms:.1f}" if ms >= 10 else f"{ms:.2f}" if ms >= 1 else f"{ms:.3f}"


def fmt_pct(p: float) -> str:
    """A percentage with about 3 significant digits."""
    return "100 %" if p == 100 else f"{p:.1f} %" if p >= 10 else f"{p:.2f} %"


def markdown_table(head: list[str], rows: list[list[str]], align: str = "") -> str:
    """A Markdown table; ``align`` one letter per column, ``r`` right-aligned."""
    align = align or "l" * len(head)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def spaced_count(n: int) -> str:
    """An integer with spaces as thousands separators (``10 000``)."""
    return f"{n:,}".replace(",", " ")
