"""`dvc plots show`'s plots of dvc.yaml: every series its own colour and its whole name in the
legend (DVC's linear template coloured by revision only, so GCN and GIN shared one colour, and
cut labels at 160 px: `sweep_connectivity/points.csv::a...`), the points drawn as they are (no
smoothing); read from `dvc plots show --json` on a copy of what it reads."""

from __future__ import annotations

import json

import yaml
from test_dvc_views import dvc, scratch_repo

TEMPLATE = "vega/templates/sweep_lines.json"


def series_of(content: dict) -> dict[str, str]:
    """Each data point's series as the template's transforms name it, by (rev, file, field):
    the template's own Vega expressions, read here in Python for the points DVC gives it."""
    model_expr, epoch_expr, series_expr = (t["calculate"] for t in content["transform"])
    assert "regexp('^(results.)?sweep_')" in model_expr and "'GCN'" in model_expr
    assert "'best epoch'" in epoch_expr and "'final epoch'" in epoch_expr
    assert "datum.rev != 'workspace'" in series_expr
    out = {}
    for point in content["data"]["values"]:
        stem = point["filename"].removeprefix("results/").removeprefix("sweep_")
        for tail in ("depth/points.csv", "connectivity/points.csv"):
            stem = stem.removesuffix(tail)
        model = stem.rstrip("_").upper() or "GCN"
        epoch = {"acc_best_epoch": "best epoch", "acc_final": "final epoch"}[point["field"]]
        out[f"{point['filename']}::{point['field']}"] = f"{model}, {epoch}"
    return out


def test_each_series_has_its_own_colour_and_its_whole_name(repo_root, tmp_path):
    plots = yaml.safe_load((repo_root / "dvc.yaml").read_text())["plots"]
    assert all(next(iter(p.values()))["template"] == TEMPLATE for p in plots)
    root = scratch_repo(tmp_path, repo_root, libraries=False)
    shown = json.loads(dvc(root, "plots", "show", "--json"))["data"]
    assert list(shown) == [next(iter(p)) for p in plots]
    names = {}
    for title, (item,) in shown.items():
        content = item["content"]
        assert content["title"] == title
        color = content["encoding"]["color"]
        assert color["field"] == "series" and color["type"] == "nominal"
        assert color["legend"]["labelLimit"] == 0  # never cut
        assert "strokeDash" not in content["encoding"] and "layer" not in content
        assert not [t for t in content["transform"] if "loess" in t]  # the points themselves
        names[title] = series_of(content)
    depth, connectivity = names.values()
    assert sorted(set(depth.values())) == ["GCN, best epoch", "GCN, final epoch"]
    assert sorted(set(connectivity.values())) == [
        "GCN, best epoch",
        "GCN, final epoch",
        "GIN, final epoch",
    ]
    assert names[next(iter(shown))] == depth
