"""A sweep's verdict: does the swept factor matter, is there a trend, and where does each point
stand against the paper's chosen point, with the tests that match the design.

A sweep is a table ``[fold-models, configurations]`` (every configuration trained on the same
folds). The omnibus tests are repeated-measures tests over the shared fold-models
(:func:`~tactilegcn.evaluation.repeated.friedman`, the primary one, and a repeated-measures
ANOVA beside it); each configuration is then compared with the reference point by the
overlap-corrected resampled t-test, Holm-corrected over the family of those comparisons. With
an equivalence margin, each comparison's two one-sided tests are Holm-corrected over the same
family too: a point is *equivalent* to the reference only when its corrected TOST p is below
alpha (nine claims of equivalence are a family as nine claims of difference are).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tactilegcn.evaluation.comparison import Comparison, from_corrected_t, holm
from tactilegcn.evaluation.repeated import corrected_t, friedman, page_trend, rm_anova


@dataclass(frozen=True)
class SweepAnalysis:
    """The tests of one sweep (see the module doc); ``against[i]`` compares ``xs[i]`` (all but
    the reference) with the reference point, its TOST p Holm-corrected over ``against`` where
    the sweep has a margin."""

    factor: str
    xs: list[int]
    means: list[float]
    n: int
    reference: int
    friedman: dict[str, Any] | None  # None for 2 configurations (the pairwise test says all)
    rm_anova: dict[str, Any]
    trend: dict[str, Any] | None
    against: list[Comparison]
    margin: float | None = None

    @property
    def equivalence_holm(self) -> list[float | None] | None:
        """Each point's TOST p, Holm-corrected over ``against`` (None without a margin)."""
        if self.margin is None:
            return None
        return [c.p_equivalence_holm for c in self.against]

    def lower(self) -> list[int]:
        """The points significantly below the reference (after Holm)."""
        return [int(c.a.split("= ")[1]) for c in self.against if c.verdict == "lower"]

    def higher(self) -> list[int]:
        return [int(c.a.split("= ")[1]) for c in self.against if c.verdict == "higher"]

    def not_different(self) -> list[int]:
        """The points not significantly apart from the reference (equivalent ones included)."""
        return [
            int(c.a.split("= ")[1]) for c in self.against if c.verdict not in ("lower", "higher")
        ]

    def equivalent(self) -> list[int]:
        """The points not significantly apart and equivalent within ``margin`` (TOST, Holm)."""
        return [int(c.a.split("= ")[1]) for c in self.against if c.verdict == "equivalent"]

    def not_shown_equivalent(self) -> list[int]:
        """The points neither significantly apart nor shown equivalent."""
        return [x for x in self.not_different() if x not in self.equivalent()]


def analyse_sweep(
    table: Any,
    xs: Sequence[int],
    factor: str,
    reference: int,
    test_share: float,
    trend: str | None = None,
    margin: float | None = None,
) -> SweepAnalysis:
    """Friedman and repeated-measures ANOVA over the sweep, Page's trend test when ``trend``
    is ``increasing`` or ``decreasing`` (along ``xs``), and every point against ``reference``
    (corrected resampled t, Holm over the points; TOST at ``margin`` where given).

    Args:
        table: ``[fold-models, configurations]`` accuracies, columns in the order of ``xs``.
        xs: the swept values (depths, ks).
        factor: its name in the comparisons' wording (``depth``, ``k``).
        reference: the value the others are compared with (the paper's chosen point).
        test_share: n_validation / n_training of one fold-model (the overlap correction).
        margin: the equivalence margin (``statistics.equivalence_margin``), or None for none.
    """
    values = np.asarray(table, dtype=float)
    xs = [int(x) for x in xs]
    if values.shape[1] != len(xs) or reference not in xs:
        raise ValueError(
            f"analyse_sweep: {values.shape[1]} columns for {len(xs)} values {xs}; reference "
            f"{reference} must be one of them"
        )
    ref = values[:, xs.index(reference)]
    comparisons = [
        from_corrected_t(
            corrected_t(values[:, j], ref, test_share, margin),
            f"{factor} = {x}",
            f"{factor} = {reference}",
            "fold-models",
        )
        for j, x in enumerate(xs)
        if x != reference
    ]
    order = np.argsort(xs)
    against = holm(comparisons, family=f"every {factor} against {factor} = {reference}")
    return SweepAnalysis(
        factor=factor,
        xs=xs,
        means=[float(m) for m in values.mean(0)],
        n=values.shape[0],
        reference=reference,
        friedman=friedman(values) if values.shape[1] >= 3 else None,
        rm_anova=rm_anova(values),
        trend=None
        if trend is None
        else page_trend(values[:, order], decreasing=trend == "decreasing"),
        against=against,
        margin=margin,
    )
