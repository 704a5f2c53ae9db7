"""The committed report (``reports/``): built from a clean tree whose results are the committed
ones, its numbers those of ``results/``, and read as the paper it claims to be."""

from __future__ import annotations

import json
import re
import subprocess

import pytest

from tactilegcn.report import paper
from tactilegcn.report.build import BODY_END

ORIENTATIONS = tuple(paper.GENERALIZATION)


@pytest.fixture(scope="module")
def report(repo_root):
    readme = (repo_root / "reports" / "README.md").read_text()
    metrics = json.loads((repo_root / "reports" / "metrics.json").read_text())
    return readme, metrics


def header_commit(readme: str, what: str) -> str:
    found = re.search(rf"^- {what}: commit `([0-9a-f]{{40}})`(.*)$", readme, re.MULTILINE)
    assert found, f"the report's header names no {what} commit"
    assert not found.group(2), f"{what}: {found.group(2)}"
    return found.group(1)


def test_the_report_was_built_from_a_clean_tree_and_names_its_results_commit(report, repo_root):
    readme, metrics = report
    assert "Warning: this report is no record of a commit" not in readme
    code, results = header_commit(readme, "code"), header_commit(readme, "results")
    assert (code, results) == (metrics["code_commit"], metrics["results_commit"])
    assert metrics["clean"] is True
    git = ["git", "-C", str(repo_root)]
    if subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True).returncode:
        pytest.skip("not a git checkout")
    if subprocess.run([*git, "cat-file", "-e", f"{code}^{{commit}}"]).returncode:
        pytest.skip("a shallow clone without the report's commit")
    # the results commit is, by git, the last one that changed results/ at the code commit
    last = subprocess.run(
        [*git, "log", "-1", "--format=%H", code, "--", "results"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert results == last
    # the results have not changed since the commit the report was built from
    changed = subprocess.run(
        [*git, "diff", "--name-only", code, "HEAD", "--", "results"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert not changed, f"results changed after the report was built: {changed}"


def test_the_report_opens_with_the_claims_and_keeps_its_body_short(report):
    readme, metrics = report
    body = readme.split(BODY_END)[0]
    assert body.count("\n") <= 250
    summary = body.split("## Reproduction")[0]
    first_table = next(line for line in summary.splitlines() if line.startswith("|"))
    assert first_table.startswith("| the paper's claim |")
    for claim in metrics["claims"]:
        assert f"| {claim['claim']} | {claim['paper']} | {claim['ours']} |" in summary
    assert " tie " not in readme and "(within noise)" not in readme
    assert not re.search(r"target \(?>=|\*\*target\*\*|Target \(", readme, re.IGNORECASE)


def test_no_placeholder_is_left_unformatted(report):
    """A string that forgot its ``f`` prints ``{name}`` or ``{name['key']}`` literally."""
    readme, _ = report
    left = re.findall(r"\{[a-z_]+(?:\[[^\]]*\])?(?::[^}]*)?\}", readme)
    assert not left, left


def test_no_list_names_the_same_thing_twice_in_a_row(report):
    """A list built from the wrong field of its items repeats one name (``the champion, the
    champion``); the body has no such list."""
    readme, _ = report
    body = readme.split(BODY_END)[0]
    repeated = re.findall(r"(?<![\w`])([`\w][^,;:()|\n]{2,40}?), \1(?=[,;).])", body)
    assert not repeated, repeated


def test_no_committed_diagnostic_is_stale(report):
    """A diagnostic made for models the pipeline no longer reports says so (``**Stale**``); the
    committed report must carry none (rerun what it names, then rebuild)."""
    readme, metrics = report
    assert "**Stale**" not in readme
    assert not [f for f in metrics["findings"] if "Stale" in f]


def test_the_claims_carry_the_numbers_of_results(report, repo_root):
    _, metrics = report
    claims = {c["claim"]: c for c in metrics["claims"]}
    protocol = json.loads((repo_root / "results/paper_protocol/metrics.json").read_text())
    ours = next(r for r in protocol["runs"] if r["run"] == "ours")
    head = claims["92.7 % validation accuracy at depth 5, k = 0"]
    assert head["ours"].startswith(f"{ours['acc_best_epoch']:.3f} [")
    assert head["paper"].startswith(f"{paper.BEST_VALIDATION_ACC:.3f}")
    gen = json.loads((repo_root / "results/generalization/metrics.json").read_text())
    test = claims["test accuracy on new objects, palm down / 45 / side"]
    ens = [gen["reproduction"]["test"][o]["ensemble"]["acc"] for o in ORIENTATIONS]
    assert test["ours"].startswith(" / ".join(f"{a:.3f}" for a in ens))
    assert (
        metrics["reproduction_test_all_ensemble"]
        == gen["reproduction"]["test"]["all"]["ensemble"]["acc"]
    )
    assert (
        metrics["champion_test_all_ensemble"] == gen["champion"]["test"]["all"]["ensemble"]["acc"]
    )
    # the depth verdict comes from the repeated-measures test, never a one-way ANOVA
    depth = claims["a depth optimum at 5 (8-8-16-16-32); shallower and deeper worse"]
    assert depth["test"].startswith("Friedman p = ")
