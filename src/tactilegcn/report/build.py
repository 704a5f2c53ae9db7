"""The report stage: read this pipeline run's results, render every section, write ``reports/``.

:func:`report_stage` reads all inputs first (:func:`tactilegcn.report.inputs.load_inputs`: a
run missing from MLflow stops it before anything is written), renders the sections in order
(:mod:`tactilegcn.report.sections`), then writes the README (summary, reproduction, beyond the
paper, appendix), ``metrics.json`` (every section's numbers, the commits) and ``headline.json``
(DVC's metrics, derived from ``metrics.json``: :mod:`tactilegcn.tracking.headlines`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

from tactilegcn.files import atomic_path
from tactilegcn.report.inputs import ReportInputs, load_inputs
from tactilegcn.report.section import Section
from tactilegcn.report.sections import APPENDIX, BEYOND, REPRODUCTION, summary
from tactilegcn.tracking.headlines import rebuild
from tactilegcn.tracking.summaries import write_json

log = logging.getLogger(__name__)

PARTS = (("Reproduction", REPRODUCTION), ("Beyond the paper", BEYOND))
BODY_END = "## Appendix"  # everything above it is the body (tests/test_report.py counts it)


def render_readme(inp: ReportInputs) -> tuple[str, list[Section]]:
    """The README's text and every rendered section (summary first)."""
    parts = [(name, [module.render(inp) for module in modules]) for name, modules in PARTS]
    extra = [module.render(inp) for module in APPENDIX]
    rendered = [s for _, sections in parts for s in sections]
    head = summary.render(inp, rendered)
    lines = list(head.lines)
    for name, sections in parts:
        lines += [f"## {name}", ""]
        for s in sections:
            lines += s.lines
    lines += [BODY_END, ""]
    for s in [*rendered, *extra]:
        lines += s.appendix
    return "\n".join(lines).rstrip() + "\n", [head, *rendered, *extra]


def report_metrics(inp: ReportInputs, sections: Sequence[Section]) -> dict[str, Any]:
    """Every section's numbers, the claims table and the commits (``reports/metrics.json``)."""
    p = inp.provenance
    out: dict[str, Any] = {
        "profile": inp.profile,
        "code_commit": p.code_commit,
        "results_commit": p.results_commit,
        "clean": p.clean,
        "claims": [c.__dict__ for s in sections for c in s.claims],
        "findings": [f.text for s in sections for f in s.findings],
    }
    for s in sections:
        out.update(s.metrics)
    return out


def report_stage(params: Mapping[str, Any]) -> dict[str, Any]:
    """Render every table, figure and the README into ``pipeline.report_dir``."""
    inp = load_inputs(params)
    for folder in (inp.tables, inp.figures):  # only what this build writes (as dvc repro does)
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.glob("*"):
            if old.is_file() and old.suffix in (".md", ".csv", ".png"):
                old.unlink()
    text, sections = render_readme(inp)
    metrics = report_metrics(inp, sections)
    write_json(inp.out / "metrics.json", metrics)
    rebuild(inp.out, "report")  # headline.json, from metrics.json alone
    with atomic_path(inp.out / "README.md") as tmp:
        tmp.write_text(text)
    body = text.split(BODY_END)[0].count("\n")
    log.info("report written to %s (profile %s, body %d lines)", inp.out, inp.profile, body)
    return metrics
