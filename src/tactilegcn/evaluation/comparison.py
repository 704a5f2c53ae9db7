"""A comparison of two things, its family's multiplicity correction, and how the report words it.

One wording for every claim of the report:

* ``higher`` / ``lower`` only when the primary test is significant (after Holm's correction
  where the comparison belongs to a family): "A is higher than B (Δ +0.020, 95 % CI [+0.005,
  +0.035]; corrected resampled t, n = 10 fold-models, p = 0.012, Holm p = 0.048)";
* ``equivalent`` only when an equivalence test (two one-sided tests at a margin fixed in
  ``conf/`` before any number was seen) rejects a difference as large as the margin, its p
  Holm-corrected over the family too where the comparison belongs to one (four claims of
  equivalence are a family as four claims of difference are);
* otherwise ``no significant difference``, with its Δ, interval and p: never "tie" and never
  "no effect" without the equivalence test.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from tactilegcn.evaluation.stats import ALPHA, format_p


@dataclass(frozen=True)
class Comparison:
    """A minus B by one named test.

    Attributes:
        a, b: what is compared (as the sentence names them).
        diff: A minus B.
        ci95: the test's 95 % interval of ``diff`` (None where it has none).
        p: the primary test's two-sided p.
        test: the test's name, as the sentence gives it.
        n: what was paired, with its unit ("10 fold-models", "10 objects, 1149 grasps").
        floor: the smallest p the test can show (a bootstrap's 1 / resamples), or None.
        p_holm: the Holm-adjusted p within ``family`` (set by :func:`holm`).
        family: the family of comparisons the correction ran over, or None.
        margin, p_equivalence: the equivalence margin and the TOST p, where tested.
        p_equivalence_holm: the TOST p Holm-adjusted within ``family`` (set by :func:`holm`
            where the family has TOST p's).
    """

    a: str
    b: str
    diff: float
    ci95: tuple[float, float] | None
    p: float
    test: str
    n: str
    floor: float | None = None
    p_holm: float | None = None
    family: str | None = None
    margin: float | None = None
    p_equivalence: float | None = None
    p_equivalence_holm: float | None = None

    @property
    def p_decisive(self) -> float:
        """The p a verdict rests on: Holm's where the comparison is one of a family."""
        return self.p if self.p_holm is None else self.p_holm

    @property
    def p_equivalence_decisive(self) -> float | None:
        """The TOST p an ``equivalent`` verdict rests on: Holm's where it was corrected."""
        return self.p_equivalence if self.p_equivalence_holm is None else self.p_equivalence_holm

    @property
    def verdict(self) -> str:
        """``higher``, ``lower``, ``equivalent`` or ``no significant difference`` (A vs B)."""
        if _below(self.p_decisive):
            return "higher" if self.diff > 0 else "lower"
        if _below(self.p_equivalence_decisive):
            return "equivalent"
        return "no significant difference"

    def numbers(self) -> str:
        """``Δ +0.020, 95 % CI [+0.005, +0.035]; corrected resampled t, n = 10, p = 0.012``."""
        parts = [f"Δ {self.diff:+.3f}"]
        if self.ci95 is not None:
            parts[0] += f", 95 % CI [{self.ci95[0]:+.3f}, {self.ci95[1]:+.3f}]"
        text = f"{parts[0]}; {self.test}, n = {self.n}, {format_p(self.p, self.floor)}"
        if self.p_holm is not None:
            text += f", Holm {format_p(self.p_holm, self.floor)}"
        if self.p_equivalence is not None:
            text += f"; TOST at ±{self.margin:g} {format_p(self.p_equivalence, self.floor)}"
            if self.p_equivalence_holm is not None:
                text += f", Holm {format_p(self.p_equivalence_holm, self.floor)}"
        return text

    def sentence(self) -> str:
        """The comparison in words, its numbers in brackets."""
        word = self.verdict
        if word in ("higher", "lower"):
            head = f"{self.a} is {word} than {self.b}"
        elif word == "equivalent":
            head = f"{self.a} and {self.b} are equivalent within ±{self.margin:g}"
        else:
            head = f"no significant difference between {self.a} and {self.b}"
        return f"{head} ({self.numbers()})"


def _below(p: float | None, alpha: float = ALPHA) -> bool:
    return p is not None and math.isfinite(p) and p < alpha


def holm(comparisons: Sequence[Comparison], family: str) -> list[Comparison]:
    """The comparisons with Holm's step-down adjusted p (``p_holm``), in their order, and, where
    any of them has a TOST p, the same correction of those (``p_equivalence_holm``).

    Sorted by p, the i-th smallest (from 0) is multiplied by (m - i), made monotone and capped
    at 1; an undefined p stays undefined and does not count in m.
    """
    adjusted = _holm_adjust([c.p for c in comparisons])
    tost = [c.p_equivalence for c in comparisons]
    tost_adjusted = (
        _holm_adjust([float("nan") if p is None else float(p) for p in tost])
        if any(p is not None for p in tost)
        else [None] * len(comparisons)
    )
    return [
        replace(
            c,
            p_holm=adjusted[i],
            p_equivalence_holm=None if tost[i] is None else tost_adjusted[i],
            family=family,
        )
        for i, c in enumerate(comparisons)
    ]


def _holm_adjust(ps: Sequence[float]) -> list[float]:
    """Holm's step-down over the finite p's; an undefined one stays NaN."""
    finite = sorted((p, i) for i, p in enumerate(ps) if math.isfinite(p))
    m = len(finite)
    adjusted = [float("nan")] * len(ps)
    running = 0.0
    for rank, (p, i) in enumerate(finite):
        running = max(running, min(1.0, (m - rank) * p))
        adjusted[i] = running
    return adjusted


def from_bootstrap(res: Mapping[str, Any], a: str, b: str) -> Comparison:
    """A :func:`~tactilegcn.evaluation.stats.paired_object_bootstrap` result as a comparison."""
    return Comparison(
        a=a,
        b=b,
        diff=float(res["diff"]),
        ci95=(float(res["ci95"][0]), float(res["ci95"][1])),
        p=float(res["p"]),
        test="paired bootstrap over the physical test objects",
        n=f"{res['n_objects']} objects, {res['n']} grasps",
        floor=1.0 / float(res["n_boot"]),
        margin=res.get("margin"),
        p_equivalence=res.get("p_equivalence"),
    )


def from_corrected_t(res: Mapping[str, Any], a: str, b: str, unit: str) -> Comparison:
    """A :func:`~tactilegcn.evaluation.repeated.corrected_t` result as a comparison."""
    return Comparison(
        a=a,
        b=b,
        diff=float(res["diff"]),
        ci95=(float(res["ci95"][0]), float(res["ci95"][1])),
        p=float(res["p"]),
        test="corrected resampled t (Nadeau-Bengio)",
        n=f"{res['n']} {unit}",
        margin=res.get("margin"),
        p_equivalence=res.get("p_equivalence"),
    )
