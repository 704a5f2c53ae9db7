"""What a report section renders: its body, its rows of the claims table, its findings, and
what it puts in the appendix.

Every section module under :mod:`tactilegcn.report.sections` has one function ``render(inputs)
-> Section``; :mod:`tactilegcn.report.build` calls them in the report's order and puts the
pieces where they belong (claims and findings into the summary, appendix lines after the body).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, set against our measurement (a row of the summary's table).

    Attributes:
        claim: the paper's claim, in a few words.
        paper: the paper's number(s).
        ours: our number(s) with their interval.
        protocol: how ours was measured (budget, statistic).
        verdict: reproduced / not reproduced / partly, in a few words.
        test: the test the verdict rests on, with its n and p.
        section: the title of the section that shows the detail.
    """

    claim: str
    paper: str
    ours: str
    protocol: str
    verdict: str
    test: str
    section: str


@dataclass(frozen=True)
class Finding:
    """A result beyond the paper: one sentence with its number and its test."""

    text: str
    section: str


@dataclass
class Section:
    """A rendered section. ``lines`` start with its heading; ``appendix`` (with its own
    ``###`` heading) goes after the body; ``metrics`` into ``reports/metrics.json``."""

    title: str
    lines: list[str]
    claims: list[Claim] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    appendix: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)


def heading(title: str, level: int = 3) -> list[str]:
    return [f"{'#' * level} {title}", ""]


def anchor(title: str) -> str:
    """The GitHub-style anchor of a heading (lower case, spaces to dashes, punctuation out)."""
    keep = "".join(ch for ch in title.lower() if ch.isalnum() or ch in " -_")
    return "#" + keep.replace(" ", "-")


def pending(what: str, how: str) -> list[str]:
    """The lines of a part whose results are not in yet."""
    return [f"*Pending:* {what} ({how}).", ""]


def fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def interval(lo: float | None, hi: float | None, digits: int = 3) -> str:
    return "" if lo is None or hi is None else f" [{lo:.{digits}f}, {hi:.{digits}f}]"
