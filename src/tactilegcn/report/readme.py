"""README's headline table, derived from the report's claims table (``reports/README.md``,
section Summary): the paper's claim, its number, ours and the verdict, each claim linking to the
report's section. One source: the report stage computes the numbers; README only shows them.

``python -m tactilegcn.report.readme`` rewrites the table between README's markers after a
report rebuild; tests/test_docs.py fails while README's copy differs.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from tactilegcn.errors import ProjectError
from tactilegcn.files import atomic_path

BEGIN = "<!-- headline: made by `python -m tactilegcn.report.readme` from reports/README.md -->"
END = "<!-- /headline -->"
COLUMNS = ("the paper's claim", "paper", "ours", "verdict")
_LINK = re.compile(r"\[(?P<text>[^\]]+)\]\((?P<anchor>#[^)]+)\)")


def claims_rows(report: str) -> list[dict[str, str]]:
    """The rows of the report's first table under ``## Summary``, by column name."""
    lines = report.split("## Summary", 1)[-1].splitlines()
    table = _first_table(lines)
    if len(table) < 3:
        raise ProjectError("reports/README.md: no claims table under '## Summary'")
    head = [c.strip() for c in table[0].strip("|").split("|")]
    return [
        dict(zip(head, (c.strip() for c in row.strip("|").split("|")), strict=True))
        for row in table[2:]
    ]


def _first_table(lines: list[str]) -> list[str]:
    out: list[str] = []
    for line in lines:
        if line.startswith("|"):
            out.append(line)
        elif out:
            break
    return out


def headline_table(report: str, report_path: str = "reports/README.md") -> str:
    """README's table: each claim linked to its section of the report."""
    rows = claims_rows(report)
    missing = [c for c in (*COLUMNS, "detail") if c not in rows[0]]
    if missing:
        raise ProjectError(f"{report_path}: the claims table lacks the columns {missing}")
    out = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for row in rows:
        link = _LINK.search(row["detail"])
        claim = row[COLUMNS[0]]
        if link:
            claim = f"[{claim}]({report_path}{link['anchor']})"
        out.append("| " + " | ".join([claim, *(row[c] for c in COLUMNS[1:])]) + " |")
    return "\n".join(out)


def readme_block(readme: str) -> str:
    """The table between README's markers."""
    if BEGIN not in readme or END not in readme:
        raise ProjectError(f"README.md: the headline markers are missing ({BEGIN} ... {END})")
    return readme.split(BEGIN, 1)[1].split(END, 1)[0].strip()


def main(root: str = ".") -> None:
    readme_path, report_path = Path(root) / "README.md", Path(root) / "reports" / "README.md"
    readme = readme_path.read_text()
    table = headline_table(report_path.read_text())
    new = readme.replace(readme_block(readme), table, 1)
    with atomic_path(readme_path) as tmp:
        Path(tmp).write_text(new)
    print(f"README.md: headline table {'unchanged' if new == readme else 'rewritten'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
