"""Command-line sugar for sweeps: ``a..b`` as an inclusive integer range.

Hydra's grammar takes ``model.depth=1..10`` as the string "1..10"; ``expand_ranges`` rewrites
it to ``model.depth=1,2,...,10`` before Hydra parses argv. Hydra's own ``range(1,11)``, lists and
everything else pass through untouched.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

_RANGE = re.compile(r"^(-?\d+)\.\.(-?\d+)$")
_OVERRIDE = re.compile(r"^([+~]{0,2}[\w./@-]+)=(.*)$")


def _expand_item(item: str) -> list[str]:
    match = _RANGE.match(item.strip())
    if not match:
        return [item]
    lo, hi = int(match.group(1)), int(match.group(2))
    if hi < lo:
        raise ValueError(f"empty range {item!r}: the end must not be below the start")
    return [str(v) for v in range(lo, hi + 1)]


def expand_ranges(argv: Sequence[str]) -> list[str]:
    """Rewrite ``key=a..b`` (also inside comma lists, ``key=0,2..4``) to explicit lists."""
    out = []
    for arg in argv:
        match = _OVERRIDE.match(arg)
        value = match.group(2) if match else ""
        if match and ".." in value and not any(c in value for c in "()[]{}'\""):
            items = [v for item in value.split(",") for v in _expand_item(item)]
            arg = f"{match.group(1)}={','.join(items)}"
        out.append(arg)
    return out
