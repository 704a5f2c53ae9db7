"""Experiments: orchestration over the MLflow adapter (:mod:`tactilegcn.tracking`).

What a configuration is and how a sweep runs it: one configuration as one run
(configuration), what makes two runs the same and which runs a sweep may reuse (identity),
Hydra's multirun as one parent run (sweep), configurations trained as one stack and the results
the stacked launcher hands their jobs (stack_groups, stacked_results), and the recipe search's
run-by-run summary and winner (trials).

The learning curves (curves) and the results files read back from MLflow (summaries) stay in
tracking: they are the format of what a run holds and of what a stage writes, and the adapter's
archive/restore needs both (it redraws a restored run's figure and names a missing run), so
they sit below this wing, which the adapter never imports.
"""
