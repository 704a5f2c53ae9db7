"""The paper_budget stage's summary of a done point, against hand-computed values."""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from tactilegcn.evaluation.paper_budget import (
    authors_points,
    point_dir,
    summarise_authors,
    summarise_point,
    train_command,
)
from tactilegcn.experiments.identity import RESUMED_TAG
from tactilegcn.tracking.summaries import MissingRunError


class FakeClient:
    """One run: its ``folds.csv`` artifact, times and tags, as MLflow's client returns them."""

    def __init__(self, folds: pd.DataFrame, tags: dict[str, str], start_ms: int, end_ms: int):
        self.folds, self.tags, self.times = folds, tags, (start_ms, end_ms)

    def download_artifacts(self, run_id, name, into):
        path = Path(into) / name
        self.folds.to_csv(path, index=False)
        return str(path)

    def get_run(self, run_id):
        info = SimpleNamespace(start_time=self.times[0], end_time=self.times[1])
        return SimpleNamespace(info=info, data=SimpleNamespace(tags=self.tags))


def two_rounds() -> pd.DataFrame:
    """2 rounds x 2 folds; round means 0.85 and 0.95 (best epoch), 0.8 and 0.9 (final)."""
    return pd.DataFrame(
        {
            "round": [1, 0, 1, 0],  # out of order: the summary sorts them
            "fold": [0, 1, 1, 0],
            "val_acc_best": [0.9, 0.8, 1.0, 0.9],
            "val_acc_final": [0.9, 0.8, 0.9, 0.8],
            "best_epoch": [100, 200, 300, 400],
            "n_train": [80] * 4,
            "n_val": [20] * 4,
        }
    )


def write_point(results: Path, point: str, train_s: float) -> None:
    where = results / "paper_budget" / point
    where.mkdir(parents=True)
    pd.DataFrame(
        [{"run_id": "r" * 32, "depth": 3, "k": 0, "rounds": 2, "folds": 2, "epochs": 512,
          "acc_best_epoch": 0.9, "acc_final": 0.85, "collapsed": 0, "members": 4,
          "train_s": train_s}]
    ).to_csv(where / "trials.csv", index=False)  # fmt: skip
    (where / "machine.json").write_text('{"device": "cpu", "cpus": 2}\n')


@pytest.mark.parametrize("tags, resumed", [({}, None), ({RESUMED_TAG: "320"}, 320)])
def test_a_point_row_sums_every_segment_and_says_where_it_resumed(tmp_path, tags, resumed):
    write_point(tmp_path, "depth3-k0", train_s=5000.0)
    client = FakeClient(two_rounds(), tags, start_ms=1_000, end_ms=1_201_000)
    point = {"point": "depth3-k0", "figure": "depth", "depth": 3, "k": 0, "width": 16}
    row, folds = summarise_point(client, point, tmp_path)
    assert row["acc_best_epoch"] == pytest.approx(0.9) and row["acc_final"] == pytest.approx(0.85)
    # 95 % t-interval over the 2 rounds' means (0.85, 0.95): 0.9 +- t(0.975, 1) * 0.05
    lo, hi = row["acc_best_epoch_lo"], row["acc_best_epoch_hi"]
    assert (hi - lo) / 2 == pytest.approx(12.7062047 * 0.05, rel=1e-6)
    assert row["best_epoch_mean"] == 250.0 and row["device"] == "cpu (2 cores)"
    # the training time over every process; the last process's run alone; where it resumed
    assert row["train_s"] == 5000.0 and row["wall_s"] == 1200.0
    assert row["resumed_after"] == resumed
    assert list(zip(folds["round"], folds["fold"], strict=True)) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_a_point_trained_at_another_configuration_is_refused(tmp_path):
    write_point(tmp_path, "depth3-k0", train_s=1.0)
    shutil.move(tmp_path / "paper_budget" / "depth3-k0", tmp_path / "paper_budget" / "depth4-k0")
    point = {"point": "depth4-k0", "figure": "depth", "depth": 4, "k": 0, "width": 16}
    with pytest.raises(MissingRunError, match=r"a run of depth 3, k 0, not depth4-k0"):
        summarise_point(FakeClient(two_rounds(), {}, 0, 1), point, tmp_path)


def params(authors: list[str]) -> dict:
    points = {"depth2-k0": {"depth": 2, "k": 0}, "depth5-k19": {"depth": 5, "k": 19}}
    return {
        "model": {"width_schedule": [8, 8, 16, 16, 32, 32, 48, 48, 64, 64]},
        "pipeline": {
            "results_dir": "results",
            "paper_budget": {"points": points, "authors": authors},
        },
    }


def test_authors_points_are_published_points_and_train_in_their_own_folder():
    found = authors_points(params(["depth5-k0", "depth5-k19"]))
    assert [(p["point"], p["figure"], p["width"]) for p in found] == [
        ("depth5-k0", "depth", 32),
        ("depth5-k19", "k", 32),
    ]
    # the headline's authors' run is the paper_protocol stage's (setting `code`)
    assert point_dir("results", "depth5-k0", "authors") == Path("results/paper_protocol/authors")
    cmd = train_command(found[1], "results")
    assert cmd[2:] == [
        "-m",
        "+experiment=paper_budget_authors",
        "model.depth=5",
        "graph.k=19",
        "sweep.summary=results/paper_budget/authors/depth5-k19",
    ]
    assert train_command({"point": "depth2-k0", "depth": 2, "k": 0}, "r")[3] == (
        "+experiment=paper_budget"
    )
    with pytest.raises(MissingRunError, match=r"'depth4-k0' is not a point of the paper's"):
        authors_points(params(["depth4-k0"]))


def test_an_authors_point_row_is_its_code_setting_run_over_five_folds(tmp_path):
    where = tmp_path / "paper_budget" / "authors" / "depth5-k19"
    where.mkdir(parents=True)
    common = {"depth": 5, "k": 19, "rounds": 1, "folds": 5, "epochs": 512, "batch_size": 1,
              "acc_final": 0.0, "acc_best_epoch": 0.0, "collapsed": 0, "members": 5}  # fmt: skip
    pd.DataFrame(
        [
            {**common, "run_id": "p" * 32, "lr": 0.01, "scaling": "minmax", "train_s": 1.0},
            {**common, "run_id": "c" * 32, "lr": 1e-4, "scaling": "none", "train_s": 3600.0},
        ]
    ).to_csv(where / "trials.csv", index=False)
    folds = pd.DataFrame(
        {
            "round": [0] * 5,
            "fold": [4, 3, 2, 1, 0],
            "val_acc_best": [0.70, 0.72, 0.74, 0.76, 0.78],
            "val_acc_final": [0.6, 0.6, 0.7, 0.7, 0.9],
            "best_epoch": [100, 200, 300, 400, 500],
            "n_train": [80] * 5,
            "n_val": [20] * 5,
        }
    )
    point = {"point": "depth5-k19", "figure": "k", "depth": 5, "k": 19, "width": 32}
    row = summarise_authors(FakeClient(folds, {}, 0, 1), point, tmp_path)
    assert row["run_id"] == "c" * 32 and row["train_s"] == 3600.0  # the code setting's run
    # mean 0.74; sample SD: squared deviations 2 x (0.04^2 + 0.02^2) = 0.004, / 4, sqrt
    assert row["acc_best_epoch"] == pytest.approx(0.74)
    assert row["acc_best_epoch_sd"] == pytest.approx(0.0316227766)
    assert row["acc_final"] == pytest.approx(0.7) and row["best_epoch_mean"] == 300.0
    assert (row["lr"], row["scaling"], row["device"]) == (1e-4, "none", "unrecorded")
    pd.read_csv(where / "trials.csv").iloc[[0]].to_csv(where / "trials.csv", index=False)
    wanted = r"expected one run at batch_size 1, lr 0.0001, scaling none \(the authors' code"
    with pytest.raises(MissingRunError, match=wanted):
        summarise_authors(FakeClient(folds, {}, 0, 1), point, tmp_path)
