"""Appendix "How the training recipe was chosen": the frozen recipe search (object-grouped
folds that no reported number uses; never the test sets)."""

from __future__ import annotations

from tactilegcn.experiments.trials import RECIPE_BUDGET_S
from tactilegcn.report.frozen import recipe_mismatches
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Section
from tactilegcn.report.tables import factor_table, recipe_table, to_markdown, write_table

TITLE = "How the training recipe was chosen"


def render(inp: ReportInputs) -> Section:
    search = inp.search
    if search is None:
        return Section(
            TITLE,
            [],
            appendix=[
                f"### {TITLE}",
                "",
                "The recipe search has not run here (`results/recipe_search/` is missing).",
                "",
            ],
        )
    write_table(recipe_table(search.ranked), inp.tables / "recipe_search")
    write_table(factor_table(search.trials), inp.tables / "recipe_factors")
    first, best = search.trials[0], search.winner
    mismatch = recipe_mismatches(inp.train, best)
    stages = ", ".join(
        f"{name.upper()} ({meta['runs']} runs, {inp.link(meta['parent_run_id'])})"
        for name, meta in search.stages.items()
    )
    appendix = [
        f"### {TITLE}",
        "",
        "The recipe (scaling, learning rate and schedule, batch size, weight decay, "
        "initialisation) was chosen by a Hydra multirun search (the frozen `recipe_search` "
        f"stage): {first['rounds']} x {first['folds']}-fold **{first['cv']}** CV (objects never "
        f"on both sides), seed {first['seed']}, {first['epochs']} epochs, at three probes (depth "
        "5 and 10 at k = 0, depth 5 at k = 23). Score: the mean final-epoch accuracy over the "
        "probes; the winner is the best recipe with no collapsed fold-model that trained within "
        f"{RECIPE_BUDGET_S:.0f} s. Recipe shorthand: `b64` batch 64, `wu=2` 2 warm-up epochs, "
        f"`wd` weight decay. Stages: {stages}; {search.runs} runs, {len(search.ranked)} recipes.",
        "",
        f"**Chosen: `{best['recipe']}`**, score {best['score']:.3f}. "
        + (
            "The profile uses exactly that recipe."
            if not mismatch
            else "**The profile differs from it:** " + "; ".join(mismatch)
        ),
        "",
        "Best ten recipes (all: [tables/recipe_search.md](tables/recipe_search.md)):",
        "",
        to_markdown(recipe_table(search.ranked, top=10)),
        "What each choice did over all runs of the search (a value's mean mixes the factors it "
        "was paired with): [tables/recipe_factors.md](tables/recipe_factors.md).",
        "",
    ]
    return Section(TITLE, [], appendix=appendix)
