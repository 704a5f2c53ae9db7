"""Checkpoints: a configuration stopped halfway continues from its last checkpoint and ends
with the same numbers, bit for bit on the CPU, as one that was never stopped."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import mlflow
import pytest
import torch
from test_failures import runs_by, start_train
from test_stacked import ring_graph, split, toy_problem

from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.checkpoints import Checkpoint
from tactilegcn.training.loop import train_stacked

EPOCHS = 7


class Stop(Exception):
    """Stands in for a kill between two epochs."""


def fit(checkpoint=None, stop_after=None, init_seed=0, shuffle_seed=1, device="cpu"):
    x, y = toy_problem(240)
    train_idx, val_idx = split(240, [150, 151, 149])
    model = StackedDenseGCN(3, in_channels=3, widths=(8, 8, 16), num_nodes=24)
    model.reset_parameters(torch.Generator().manual_seed(init_seed))
    model.to(device)

    def on_epoch(state):
        if stop_after is not None and state.epoch == stop_after:
            raise Stop

    history = train_stacked(
        model,
        x,
        y,
        train_idx,
        val_idx,
        normalized_adjacency(ring_graph(), 24),
        epochs=EPOCHS,
        batch_size=16,
        lr=0.01,
        weight_decay=5e-4,
        generator=torch.Generator().manual_seed(shuffle_seed),
        on_epoch=on_epoch,
        lr_schedule="cosine",  # the learning rate depends on the global step: it must resume
        warmup_epochs=1.5,
        grad_clip=1.0,
        checkpoint=checkpoint,
    )
    return model, history


def assert_same(a, b):
    (model_a, hist_a), (model_b, hist_b) = a, b
    for (name, p), q in zip(
        model_a.state_dict().items(), model_b.state_dict().values(), strict=True
    ):
        assert torch.equal(p, q), name
    for field in ("train_loss", "val_acc", "val_pos_rate"):
        assert torch.equal(getattr(hist_a, field), getattr(hist_b, field)), field


@pytest.fixture(scope="module")
def uninterrupted():
    return fit()


@pytest.mark.parametrize("stop_after", [3, 5, 6])
def test_a_resumed_run_equals_an_uninterrupted_one_bit_for_bit(tmp_path, uninterrupted, stop_after):
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        fit(Checkpoint(path, every=2, key="k"), stop_after=stop_after)
    saved = torch.load(path, weights_only=True)
    # stopped as epoch `stop_after` ended, before its own checkpoint: the multiple of 2 before
    assert saved["epoch"] == (stop_after - 1) // 2 * 2
    assert saved["train_loss"].shape == (saved["epoch"], 3)  # the history so far
    # the rerun starts from other weights and another shuffle seed: the checkpoint must win
    resumed = Checkpoint(path, every=2, key="k")
    got = fit(resumed, init_seed=5, shuffle_seed=9)
    assert resumed.resumed_epoch == saved["epoch"]
    assert_same(got, uninterrupted)


def test_no_checkpoint_after_the_last_epoch_and_none_before_the_first_multiple(tmp_path):
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        fit(Checkpoint(path, every=3, key="k"), stop_after=2)
    assert not path.exists()
    fit(Checkpoint(path, every=7, key="k"))  # epoch 7 is the last: nothing left to resume
    assert not path.exists()


def test_a_checkpoint_of_another_run_is_set_aside(tmp_path, uninterrupted, caplog):
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        fit(Checkpoint(path, every=2, key="other"), stop_after=3)
    fresh = Checkpoint(path, every=2, key="k")
    assert_same(fit(fresh), uninterrupted)
    assert fresh.resumed_epoch == 0
    assert (tmp_path / "ck.pt.bad").exists() and "for another run" in caplog.text


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_an_unreadable_checkpoint_is_set_aside(tmp_path, uninterrupted, caplog, damage):
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        fit(Checkpoint(path, every=2, key="k"), stop_after=3)
    data = path.read_bytes()
    path.write_bytes(
        {"truncated": data[: len(data) // 2], "garbage": b"x" * 999, "empty": b""}[damage]
    )
    fresh = Checkpoint(path, every=2, key="k")
    assert_same(fit(fresh), uninterrupted)
    assert fresh.resumed_epoch == 0
    assert (tmp_path / "ck.pt.bad").exists() and "unreadable" in caplog.text


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_a_resumed_run_on_the_gpu_matches_an_uninterrupted_one(tmp_path):
    """On CUDA the tolerance is float32 rounding (cuBLAS may pick other kernels per call)."""
    want = fit(device="cuda")
    path = tmp_path / "ck.pt"
    with pytest.raises(Stop):
        fit(Checkpoint(path, every=2, key="k"), stop_after=5, device="cuda")
    got = fit(Checkpoint(path, every=2, key="k"), device="cuda")
    for p, q in zip(got[0].state_dict().values(), want[0].state_dict().values(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(got[1].val_acc, want[1].val_acc, rtol=0, atol=1 / 90)


def test_checkpoint_every_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="checkpoint every must be >= 1"):
        Checkpoint(tmp_path / "ck.pt", every=0)


@pytest.mark.slow
def test_a_killed_configuration_resumes_and_logs_what_an_uninterrupted_one_logs(
    repo_root, graph_root, tmp_path
):
    """train.py SIGTERMed after a checkpoint, rerun: the run equals one never stopped."""
    from tactilegcn.experiments.identity import CONFIG_KEY_TAG, RESUMED_TAG

    args = ("model.depth=2", "train.epochs=12", "train.checkpoint_every=4", "train.threads=1")
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    client = mlflow.MlflowClient(uri)
    proc = start_train(repo_root, graph_root, tmp_path, *args)
    deadline = time.time() + 300
    while not list((tmp_path / "checkpoints").glob("*.pt")):
        assert proc.poll() is None and time.time() < deadline, proc.stderr.read()[-3000:]
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 130, proc.stderr.read()[-3000:]
    (killed,) = runs_by(client, status="KILLED")
    (ck,) = (tmp_path / "checkpoints").glob("*.pt")
    assert ck.stem == killed.data.tags[CONFIG_KEY_TAG]  # named by the configuration's key

    again = start_train(repo_root, graph_root, tmp_path, *args)
    assert again.wait(timeout=300) == 0, again.stderr.read()[-3000:]
    (resumed,) = runs_by(client, status="FINISHED")
    assert int(resumed.data.tags[RESUMED_TAG]) in range(4, 12, 4)
    assert not ck.exists()  # removed once its run finished

    clean = tmp_path / "clean"
    clean.mkdir()
    proc = start_train(repo_root, graph_root, clean, *args, "train.checkpoint_every=0")
    assert proc.wait(timeout=300) == 0, proc.stderr.read()[-3000:]
    clean_client = mlflow.MlflowClient(f"sqlite:///{clean}/mlflow.db")
    (want,) = runs_by(clean_client, status="FINISHED")
    got_m = {k: v for k, v in resumed.data.metrics.items() if k != "time/train_s"}
    want_m = {k: v for k, v in want.data.metrics.items() if k != "time/train_s"}
    assert got_m == want_m
    for key in ("val/acc", "train/loss"):
        history = [
            [(m.step, m.value) for m in c.get_metric_history(r.info.run_id, key)]
            for c, r in ((client, resumed), (clean_client, want))
        ]
        assert history[0] == history[1] and len(history[0]) == 12
    tables = []
    for c, r, into in ((client, resumed, tmp_path / "a"), (clean_client, want, tmp_path / "b")):
        into.mkdir()
        folder = Path(c.download_artifacts(r.info.run_id, "", str(into)))
        tables.append([(folder / f).read_text() for f in ("folds.csv", "fold_curves.csv")])
    assert tables[0] == tables[1]
    assert resumed.data.tags[CONFIG_KEY_TAG] == want.data.tags[CONFIG_KEY_TAG]
