"""The tactile-image layout and TactileCNN as a zoo member. Expected values: the coordinates CSV
read here on its own, cells worked out by hand from it (12 x 11: X over rows, Z over columns),
torch's own flips and ``rot90``."""

import copy
import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from tactilegcn.data.tactile_image import grid_layout, image_matrix
from tactilegcn.models.ensemble import MemberEnsemble
from tactilegcn.models.tactile_cnn import TactileCNN, hflip, rotate

REPO = Path(__file__).resolve().parents[1]
CSV = REPO / "src" / "tactilegcn" / "data" / "resources" / "taxel_coordinates.csv"
# the sensor is mirror symmetric in Z: taxel t (1..10) and t + 10 share X, Z negated; so 22 and 23
MIRROR = [*range(10, 20), *range(0, 10), 20, 22, 21, 23]  # 0-based node of each node's mirror


def coords_xz() -> np.ndarray:
    with CSV.open(newline="") as fh:
        return np.array([[float(r["x_in"]), float(r["z_in"])] for r in csv.DictReader(fh)])


def test_layout_distinct_cells_checked_by_hand() -> None:
    layout = grid_layout(12, 11)
    assert layout.shape == (24, 2) and len({tuple(c) for c in layout.tolist()}) == 24
    assert (layout >= 0).all() and (layout[:, 0] < 12).all() and (layout[:, 1] < 11).all()
    # taxel 1: x 0.386 (largest) -> row 11; z 0.157 -> (0.157 + 0.285) / 0.570 * 10 = 7.75 -> 8
    assert layout[0].tolist() == [11, 8]
    assert layout[9].tolist() == [0, 8]  # taxel 10, the smallest X
    # taxel 24: (0.0753 + 0.3969) / 0.7834 * 11 = 6.63 -> row 7; z = 0 -> column 5, the centre
    assert layout[23].tolist() == [7, 5]
    assert layout[20].tolist() == [9, 5]  # taxel 21: 0.6549 * 11 = 8.87 -> 9
    assert layout[5, 1] == 10 and layout[15, 1] == 0  # taxels 6 and 16: the largest, smallest Z


def test_layout_preserves_order_and_mirror() -> None:
    layout, xz = grid_layout(12, 11), coords_xz()
    for a in range(24):
        for b in range(24):
            if xz[a, 0] < xz[b, 0]:
                assert layout[a, 0] <= layout[b, 0], (a + 1, b + 1)
            if xz[a, 1] < xz[b, 1]:
                assert layout[a, 1] <= layout[b, 1], (a + 1, b + 1)
    mirrored = layout[MIRROR]
    assert (mirrored[:, 0] == layout[:, 0]).all()
    assert (mirrored[:, 1] == 10 - layout[:, 1]).all()


@pytest.mark.parametrize(("height", "width"), [(5, 5), (6, 4), (4, 7)])
def test_layout_collisions_resolved(height: int, width: int) -> None:
    layout = grid_layout(height, width)
    assert len({tuple(c) for c in layout.tolist()}) == 24
    assert (layout[:, 0] < height).all() and (layout[:, 1] < width).all()
    np.testing.assert_array_equal(layout, grid_layout(height, width))
    assert layout[0].tolist() == [height - 1, round(0.7753 * (width - 1))]  # first placed: as is
    with pytest.raises(ValueError, match="fewer than 24"):
        grid_layout(4, 5)


def test_image_fill_none_is_one_cell_per_electrode() -> None:
    layout = grid_layout()
    m = image_matrix(layout, 12, 11, "none")
    assert m.shape == (132, 24)
    for i in range(24):
        image = (m @ np.eye(24)[i]).reshape(12, 11)
        assert image.sum() == 1.0 and image[tuple(layout[i])] == 1.0


def test_image_fill_nearest_is_voronoi() -> None:
    layout = grid_layout()
    values = np.arange(1.0, 25.0)  # taxel numbers, all distinct
    image = (image_matrix(layout, 12, 11, "nearest") @ values).reshape(12, 11)
    assert set(image.ravel().tolist()) <= set(values.tolist())
    for i in range(24):
        assert image[tuple(layout[i])] == i + 1
    assert image[0, 0] == 20  # taxel 20 at (0, 2) is 2 away; 16 at (4, 0) is 4
    assert image[0, 5] == 8  # taxels 8 (2, 6) and 18 (2, 4) tie at sqrt(5): the lower number
    with pytest.raises(ValueError, match="fill"):
        image_matrix(layout, 12, 11, "linear")


def cnn(**kwargs) -> TactileCNN:
    args = {"depth": 1, "width_schedule": [8, 8], "hidden_channels": 16}
    return TactileCNN(**(args | kwargs))


def test_output_shape_log_probs_and_graph_ignored() -> None:
    torch.manual_seed(0)
    model = cnn(depth=2, head_activation="relu").eval()
    x, op = torch.randn(5, 24, 3), TactileCNN.graph_operator(torch.tensor([[0], [1]]), 24)
    torch.testing.assert_close(op, torch.eye(24))
    assert (out := model(x, op)).shape == (5, 2)
    torch.testing.assert_close(out.exp().sum(dim=1), torch.ones(5))
    torch.testing.assert_close(model(x, torch.randn(24, 24)), out)


def test_eval_mode_is_deterministic_and_unaugmented() -> None:
    torch.manual_seed(1)
    model, plain = cnn(flip=True, rotate_deg=10.0).eval(), cnn().eval()
    plain.load_state_dict(model.state_dict())
    x, op = torch.randn(8, 24, 3), torch.eye(24)
    torch.testing.assert_close(model(x, op), model(x, op), rtol=0, atol=0)
    torch.testing.assert_close(model(x, op), plain(x, op), rtol=0, atol=0)


def test_hflip_hand_made_and_sensor_mirror() -> None:
    image = torch.tensor([[[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]]])
    expected = torch.tensor([[[[3.0, 2.0, 1.0], [6.0, 5.0, 4.0]]]])
    torch.testing.assert_close(hflip(image), expected)
    model, layout, x = cnn(fill="none"), grid_layout(), torch.randn(4, 24, 3)
    assert (images := model.images(x)).shape == (4, 3, 12, 11)  # finger f in channel f
    for i in range(24):
        torch.testing.assert_close(images[:, :, layout[i, 0], layout[i, 1]], x[:, i, :])
    # on our layout a flip is the sensor's own mirror: the image of the mirrored readings
    torch.testing.assert_close(hflip(images), model.images(x[:, MIRROR]))


def test_training_flips_some_samples() -> None:
    torch.manual_seed(2)
    model = cnn(flip=True).train()
    out = model.augment(images := model.images(torch.randn(64, 24, 3)))
    same = (out == images).flatten(1).all(1)
    flipped = (out == hflip(images)).flatten(1).all(1)
    assert (same | flipped).all() and same.any() and flipped.any()


def test_rotate_matches_rot90_and_keeps_cell_units() -> None:
    square = torch.arange(25.0).reshape(1, 1, 5, 5)
    quarter = torch.tensor([math.pi / 2])
    torch.testing.assert_close(rotate(square, quarter), torch.rot90(square, 1, (-2, -1)))
    torch.testing.assert_close(rotate(square, -quarter), torch.rot90(square, -1, (-2, -1)))
    # 13 x 11: a point 3 rows below the centre (6, 5) turns to 3 columns right of it, (6, 8)
    point, expected = torch.zeros(2, 1, 1, 13, 11)
    point[0, 0, 9, 5] = expected[0, 0, 6, 8] = 1.0
    torch.testing.assert_close(rotate(point, quarter), expected)
    torch.testing.assert_close(rotate(im := torch.randn(3, 3, 12, 11), torch.zeros(3)), im)


def test_reset_parameters_bounds() -> None:
    model = cnn(batch_norm=False)
    conv = model.convs[0]
    for init, bound in (("glorot", math.sqrt(6 / (27 + 72))), ("kaiming", math.sqrt(6 / 27))):
        model.reset_parameters(init)
        assert conv.weight.abs().max() <= bound and conv.weight.abs().max() > 0.8 * bound
        assert (conv.bias == 0).all()
    with pytest.raises(ValueError, match="train.init"):
        model.reset_parameters("xavier")


def test_ensemble_equals_members_in_eval() -> None:
    torch.manual_seed(3)
    members = [cnn(depth=2, flip=True, rotate_deg=10.0) for _ in range(3)]
    for m in members:  # running statistics away from their initial 0 / 1
        for norm in m.norms:
            norm.running_mean.uniform_(-1, 1)
            norm.running_var.uniform_(0.5, 2)
        m.eval()
    ens = MemberEnsemble(members).eval()
    out = ens(x := torch.randn(3, 6, 24, 3), op := torch.eye(24))
    for i, m in enumerate(members):
        torch.testing.assert_close(out[i], m(x[i], op), rtol=0, atol=1e-6)


def test_ensemble_trains_under_vmap_with_augmentation() -> None:
    torch.manual_seed(4)
    ens = MemberEnsemble([cnn(depth=2, flip=True, rotate_deg=10.0) for _ in range(3)]).train()
    out = ens(torch.randn(3, 16, 24, 3), torch.eye(24))
    assert out.shape == (3, 16, 2)
    out[..., 0].sum().backward()
    for name, p in ens.named_parameters():  # every member's every tensor gets a gradient
        assert p.grad.flatten(1).abs().sum(1).gt(0).all(), name
    means = ens.norms__0__running_mean  # the stacked buffer, [3, 8], updated in place
    assert means.shape == (3, 8) and (means != 0).all()
    assert not torch.equal(means[0], means[1]) and not torch.equal(means[1], means[2])


def test_ensemble_members_draw_their_own_augmentation() -> None:
    torch.manual_seed(5)
    one = cnn(batch_norm=False, flip=True, rotate_deg=10.0)
    ens = MemberEnsemble([copy.deepcopy(one) for _ in range(3)]).train()
    x = torch.randn(1, 8, 24, 3).expand(3, -1, -1, -1)
    out = ens(x, torch.eye(24))
    assert not torch.allclose(out[0], out[1]) and not torch.allclose(out[1], out[2])
    torch.testing.assert_close(ens.eval()(x, torch.eye(24))[0], one.eval()(x[0], torch.eye(24)))


def test_config_keys_are_constructor_arguments() -> None:
    cfg = yaml.safe_load((REPO / "conf" / "model" / "tactile_cnn.yaml").read_text())
    assert cfg.pop("_target_") == "tactilegcn.models.tactile_cnn.TactileCNN"
    model = TactileCNN(**cfg, in_channels=3, num_nodes=24, num_classes=2).eval()
    assert model(torch.randn(2, 24, 3), torch.eye(24)).shape == (2, 2)
