"""The code blocks of README.md and docs/*.md, and how tests/test_docs.py runs them.

Every fenced ``bash`` or ``python`` block is run; other languages (``yaml``, ``text``, ...) are
shown, not run. An HTML comment on the line right above a fence says how:

``<!-- test: skip REASON -->``
    not run; REASON says why (a reason is required).
``<!-- test: ci -->``
    run by CI itself: every command of the block must appear in ``.ci/run`` or
    ``scripts/ci-pipeline.sh`` (checked), so the docs and CI cannot drift apart.
``<!-- test: background URL -->``
    a server: started in the background, the page goes on once URL answers, and it is stopped
    when the page's last block has run.
``<!-- test: output -->``
    (on a ``text`` block) the standard output the block before it must print, exactly (ends of
    lines and the last newline aside).

A page's first line may say what its blocks need, as ``<!-- test-page: NEEDS -->``:

``data``
    the downloaded CSVs and graph caches (``dvc repro download graphs``);
``store``
    the data and the MLflow store a fresh clone's main command restores (``tactilegcn
    restore-runs``);
``ui``
    ``mlflow ui`` already running on its port 5000, as a user has it open while following the
    page (so the page's own servers must take other ports).

A page that needs any of them runs in the slow tier; a page that needs nothing runs in the fast tier
and its blocks must be quick. Each page's blocks run in order in one scratch copy of the project
(its working tree, a git repository of its own), one process a block, in the activated
``.venv``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

RUN_LANGUAGES = ("bash", "python")
BLOCK_KEYS = ("skip", "ci", "background", "output")
PAGE_NEEDS = ("data", "store", "ui")
_FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})(?P<info>[^`]*)$")
_DIRECTIVE = re.compile(r"^\s*<!--\s*test:\s*(?P<key>[\w-]+)\s*(?P<arg>.*?)\s*-->\s*$")
_PAGE = re.compile(r"^\s*<!--\s*test-page:\s*(?P<needs>[\w ,-]*?)\s*-->\s*$")


class DocError(ValueError):
    """A page whose blocks or directives the runner cannot take."""


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    key: str | None = None  # the directive above it, if any
    arg: str = ""

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"

    @property
    def runs(self) -> bool:
        return self.lang in RUN_LANGUAGES and self.key not in ("skip", "ci")


@dataclass
class Page:
    path: Path
    needs: tuple[str, ...] = ()
    blocks: list[Block] = field(default_factory=list)

    @property
    def slow(self) -> bool:
        return bool(self.needs)

    @property
    def runnable(self) -> list[Block]:
        return [b for b in self.blocks if b.runs]


def parse_page(path: Path, text: str | None = None) -> Page:
    """The page's blocks with their directives; :class:`DocError` names the line of a bad one."""
    lines = (path.read_text() if text is None else text).splitlines()
    page = Page(path)
    if lines and (m := _PAGE.match(lines[0])):
        page.needs = tuple(n for n in re.split(r"[\s,]+", m["needs"]) if n)
        bad = [n for n in page.needs if n not in PAGE_NEEDS]
        if bad:
            raise DocError(f"{path}:1: test-page needs {bad}; known: {', '.join(PAGE_NEEDS)}")
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, fence, indent = i, m["fence"], len(m["indent"])
        lang = (m["info"].split() or [""])[0].lower()
        body = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            line = lines[i]  # a fence indented by n spaces (in a list) indents its lines by n
            body.append(line[indent:] if not line[:indent].strip() else line.lstrip())
            i += 1
        if i == len(lines):
            raise DocError(f"{path}:{start + 1}: a code block that is never closed")
        i += 1
        key, arg = _directive(path, lines, start)
        page.blocks.append(Block(path, start + 1, lang, "\n".join(body) + "\n", key, arg))
    _check(page)
    return page


def _directive(path: Path, lines: list[str], fence: int) -> tuple[str | None, str]:
    above = lines[fence - 1] if fence > 0 else ""
    if "test:" not in above:
        return None, ""
    m = _DIRECTIVE.match(above)
    if not m or m["key"] not in BLOCK_KEYS:
        raise DocError(
            f"{path}:{fence}: unknown test directive {above.strip()!r}; known: "
            f"{', '.join(BLOCK_KEYS)}"
        )
    return m["key"], m["arg"]


def _check(page: Page) -> None:
    for n, block in enumerate(page.blocks):
        if block.key == "skip" and not block.arg:
            raise DocError(f"{block.where}: `test: skip` needs a reason")
        if block.key == "background" and not block.arg.startswith("http"):
            raise DocError(f"{block.where}: `test: background` needs the URL to wait for")
        if block.key == "output":
            before = page.blocks[n - 1] if n else None
            if before is None or not before.runs or before.key == "background":
                raise DocError(f"{block.where}: `test: output` follows no block that runs")
        if block.key in ("ci", "background") and block.lang != "bash":
            raise DocError(f"{block.where}: `test: {block.key}` is for bash blocks")


def commands(code: str) -> list[str]:
    """The commands of a shell block: its lines without comments, continuations joined."""
    joined = re.sub(r"\s*\\\n\s*", " ", code)
    out = []
    for line in joined.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def doc_pages(root: Path) -> list[Path]:
    """README.md and every page of the manual, relative to ``root``."""
    return [Path("README.md"), *sorted(p.relative_to(root) for p in (root / "docs").rglob("*.md"))]
