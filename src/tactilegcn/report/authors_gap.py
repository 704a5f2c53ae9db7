"""The recipe or the data/code? The authors' protocol at the points furthest from the paper.

Per figure, the point furthest from the paper is the largest |ours - paper| (best epoch, the
paper's statistic) over the figure's points, each at the paper's budget where it is done, else at
the laptop budget. At each point of ``pipeline.paper_budget.authors`` the authors' own protocol
(batch 1, raw readings, lr 1e-4, 512 epochs, 1 x 5 folds) ran beside ours; its verdict, fixed
before any of those runs:

* within the tolerance of the paper: **the recipe** (the authors' protocol reproduces the paper's
  value there, ours does not);
* off on the same side as ours: **not the recipe** (the authors' protocol on this data and code
  misses the paper's value too: the gap lies in the data or the code);
* off on the other side: **the recipe, and more** (the authors' protocol overshoots the other way).

Beside the verdict, described and not part of the rule (it was added after the runs): the share
of our distance from the paper that the authors' protocol closes, (ours - authors) / (ours -
paper): 1 lands on the paper's value, 0 on ours, above 1 past the paper, below 0 further from
the paper than ours.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import pandas as pd

from tactilegcn.report.sweep_data import Sweep


@dataclass(frozen=True)
class Distance:
    """One point's distance from the paper, at the budget it was measured at."""

    x: int
    ours: float
    paper: float
    budget: str  # "paper's budget" or "laptop budget"

    @property
    def diff(self) -> float:
        return self.ours - self.paper


def distances(laptop: Sweep, budget: Sweep | None, paper: Mapping[int, float]) -> list[Distance]:
    """Per swept value with a paper's value: ours at the paper's budget where done, else laptop."""
    done = {}
    if budget is not None:
        done = dict(zip(budget.points["x"], budget.points["acc_best_epoch"], strict=True))
    out = []
    for x, lap in zip(laptop.points["x"], laptop.points["acc_best_epoch"], strict=True):
        if int(x) not in paper:
            continue
        if int(x) in done:
            out.append(Distance(int(x), float(done[int(x)]), paper[int(x)], "paper's budget"))
        else:
            out.append(Distance(int(x), float(lap), paper[int(x)], "laptop budget"))
    return out


def furthest(found: list[Distance]) -> Distance | None:
    """The point furthest from the paper (the lower swept value on a tie)."""
    return max(found, key=lambda d: (round(abs(d.diff), 9), -d.x)) if found else None


def verdict(authors: float, ours: float, paper: float, tolerance: float) -> str:
    """What the authors' protocol at a point says about ours's distance from the paper there."""
    d_auth, d_ours = authors - paper, ours - paper
    if abs(d_auth) <= tolerance:
        return "the recipe"
    if d_auth * d_ours > 0:
        return "not the recipe"
    return "the recipe, and more"


def share_closed(authors: float, ours: float, paper: float) -> float | None:
    """The share of our distance from the paper that the authors' protocol closes (None when
    ours equals the paper's value, so there is no distance to close)."""
    gap = ours - paper
    return None if abs(gap) < 1e-9 else (ours - authors) / gap


def authors_table(
    authors: pd.DataFrame,
    found: Mapping[str, list[Distance]],
    tolerance: float,
) -> pd.DataFrame:
    """Per authors' point (``authors.csv``): the paper's value, ours (and at which budget), the
    authors' protocol (mean and SD over its 5 fold-models) and the verdict; pending ones too."""
    rows = []
    for r in authors.to_dict("records"):
        figure = "depth" if int(r["k"]) == 0 else "k"
        x = int(r["depth"]) if figure == "depth" else int(r["k"])
        d = next((d for d in found[figure] if d.x == x), None)
        if d is None:
            continue
        row = {
            "point": r["point"],
            "paper": d.paper,
            "ours_best_epoch": d.ours,
            "ours_budget": d.budget,
            "status": r["status"],
        }
        if r["status"] == "done":
            row.update(
                authors_best_epoch=float(r["acc_best_epoch"]),
                authors_best_sd=float(r["acc_best_epoch_sd"]),
                authors_final=float(r["acc_final"]),
                authors_collapsed=f"{int(r['collapsed'])}/{int(r['members'])}",
                verdict=verdict(float(r["acc_best_epoch"]), d.ours, d.paper, tolerance),
                share_closed=share_closed(float(r["acc_best_epoch"]), d.ours, d.paper),
                protocol=protocol_text(r),
            )
        rows.append(row)
    return pd.DataFrame(rows)


def _lr_text(lr: float) -> str:
    """0.01 as ``0.01``, 0.0001 as ``1e-4``."""
    return f"{lr:g}" if lr >= 1e-3 else f"{lr:.0e}".replace("e-0", "e-")


def protocol_text(r: Mapping[str, object]) -> str:
    """What one authors' run ran, from its own row of ``authors.csv`` (not restated)."""
    scaling = "raw readings" if r["scaling"] == "none" else f"`{r['scaling']}` scaling"
    return (
        f"batch {int(r['batch_size'])}, {scaling}, lr {_lr_text(float(r['lr']))}, "
        f"{int(r['epochs'])} epochs, {int(r['rounds'])} x {int(r['folds'])} folds"
    )


def _protocols(table: pd.DataFrame) -> str:
    """The done runs' settings: once when they agree, else per point."""
    if "protocol" not in table:
        return ""
    done = table[table["status"] == "done"]
    found = list(dict.fromkeys(done["protocol"]))
    if not found:
        return ""
    if len(found) == 1:
        return f" ({found[0]}; best epoch, mean ± SD over the fold-models)"
    each = "; ".join(f"{p}: {t}" for p, t in zip(done["point"], done["protocol"], strict=True))
    return f" (the runs differ: {each}; best epoch, mean ± SD over the fold-models)"


def _point_name(figure: str, x: int) -> str:
    return f"depth {x}" if figure == "depth" else f"k = {x}"


def _share_text(share: float | None) -> str:
    if share is None or pd.isna(share):
        return ""
    if share < 0:
        return " (further from the paper than ours)"
    return f" (closes {share * 100:.0f} % of our distance)"


def authors_bullet(table: pd.DataFrame, found: Mapping[str, list[Distance]]) -> str:
    """One bullet: each authors' point against the paper and ours, and whether the rule's
    furthest points (now) have their authors' run."""
    parts = []
    for r in table.to_dict("records"):
        if r["status"] != "done":
            parts.append(f"{r['point']} pending")
            continue
        parts.append(
            f"{r['point']}: {r['authors_best_epoch']:.3f} ± {r['authors_best_sd']:.3f} against "
            f"the paper's {r['paper']:.3f} and our {r['ours_best_epoch']:.3f} "
            f"({r['ours_budget']}): **{r['verdict']}**{_share_text(r.get('share_closed'))}"
        )
    covered = set(table["point"]) if len(table) else set()
    far = []
    for figure, found_here in found.items():
        d = furthest(found_here)
        if d is None:
            continue
        name = f"depth{d.x}-k0" if figure == "depth" else f"depth5-k{d.x}"
        where = "listed" if name in covered else "not listed"
        far.append(f"{_point_name(figure, d.x)} ({d.diff:+.3f}, {d.budget}; {where})")
    return (
        "- **The recipe or the data/code?** The authors' protocol" + _protocols(table) + " at "
        "the points furthest from the paper (the share of our distance closed is described, "
        "not ruled on): " + "; ".join(parts or ["none run"]) + ". Furthest now, "
        "per figure: " + ", ".join(far) + " ([tables/authors_points.md]"
        "(tables/authors_points.md))."
    )
