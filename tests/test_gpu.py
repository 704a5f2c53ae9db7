"""GPU results match CPU results (skipped without CUDA)."""

import pytest
import torch

from tactilegcn.models.gcn import normalized_adjacency
from tactilegcn.models.stacked_gcn import StackedDenseGCN
from tactilegcn.training.loop import train_stacked
from tactilegcn.training.runtime import resolve_device

pytestmark = pytest.mark.gpu


def test_auto_device_picks_what_is_there():
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert resolve_device("cpu") == torch.device("cpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_stacked_training_on_gpu_matches_cpu():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(90, 24, 3, generator=gen, dtype=torch.float64)
    y = (x[:, :, 0].mean(1) > 0).long()
    train_idx = [torch.arange(0, 60), torch.arange(30, 90)]
    val_idx = [torch.arange(60, 90), torch.arange(0, 30)]
    ring = torch.stack([torch.arange(24), (torch.arange(24) + 1) % 24])
    adj = normalized_adjacency(ring, 24, dtype=torch.float64)
    histories, weights = [], []
    for device in ("cpu", "cuda"):
        model = StackedDenseGCN(2).double()
        model.reset_parameters(torch.Generator().manual_seed(1))
        model.to(device)
        hist = train_stacked(
            model,
            x.to(device),
            y.to(device),
            train_idx,
            val_idx,
            adj,
            epochs=3,
            batch_size=16,
            lr=0.01,
            weight_decay=5e-4,
            generator=torch.Generator().manual_seed(2),
        )
        histories.append(hist)
        weights.append(torch.cat([p.detach().cpu().flatten() for p in model.parameters()]))
    torch.testing.assert_close(
        histories[0].train_loss, histories[1].train_loss, atol=1e-8, rtol=1e-8
    )
    torch.testing.assert_close(weights[0], weights[1], atol=1e-8, rtol=1e-8)
