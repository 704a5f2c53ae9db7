"""``TactileCNN``: a small CNN on tactile images, after Zapata-Impata et al., as a zoo member.

Each grasp's readings [24, 3] are scattered into a [3, height, width] image, one channel per
finger (index, middle, thumb), by the fixed matrix of :func:`tactilegcn.data.tactile_image.
image_matrix` (a buffer), then ``depth`` convolutions of widths ``width_schedule[:depth]`` (size
kept by padding, BatchNorm2d when ``batch_norm``, ReLU), flattened into
``Linear(..., hidden_channels)``, the head activation and ``Linear(hidden_channels, 2)``.

The earlier work standardised each finger's image on its own. That is not done here: the
project's ``train.scaling=per_grasp`` already standardises each grasp's fingers over their 24
electrodes, which is the same thing for an image built from those 24 values (up to how many
cells each electrode fills). Run it so: ``python train.py model=tactile_cnn
train.scaling=per_grasp``.

The CNN ignores the graph: :meth:`TactileCNN.graph_operator` returns the identity only to keep
the member contract of :mod:`tactilegcn.models.dense`, and ``forward`` never reads ``op``.

Augmentation (the earlier work's flips and rotations) happens in ``forward`` in training mode
only, per sample, with torch's global generator (the trainer seeds it); it works under
``torch.func.vmap(..., randomness="different")`` (:class:`~tactilegcn.models.ensemble.
MemberEnsemble`), so each member draws its own flips and angles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from tactilegcn.data.tactile_image import grid_layout, image_matrix
from tactilegcn.models.dense import init_weight_
from tactilegcn.models.gcn import head_activation_fn, widths_for_depth


def hflip(images: Tensor) -> Tensor:
    """Mirror images [..., height, width] left to right (column ``c`` to ``width - 1 - c``)."""
    return images.flip(-1)


def rotate(images: Tensor, angle: Tensor) -> Tensor:
    """Rotate images [B, C, height, width] about their centre by ``angle`` [B] radians (in cell
    units, so a non-square grid is not sheared), bilinear, zeros outside the image.

    Positive angles turn the picture from the +row axis toward the +column axis, as
    ``torch.rot90(images, 1, dims=(-2, -1))`` does at 90 degrees on a square grid.
    """
    height, width = images.shape[-2:]
    cos, sin = torch.cos(angle), torch.sin(angle)
    aspect, zero = height / width, torch.zeros_like(cos)
    # theta maps each output cell to the input point it samples, in grid_sample's normalised
    # coordinates (x across the width scaled by 2 / width, y down the height by 2 / height)
    theta = torch.stack(
        [
            torch.stack([cos, -sin * aspect, zero], dim=-1),
            torch.stack([sin / aspect, cos, zero], dim=-1),
        ],
        dim=-2,
    )  # [B, 2, 3]
    # the sampling grid by hand, not F.affine_grid: vmap has no batching rule for it
    opts = {"device": images.device, "dtype": images.dtype}
    xs = (2 * torch.arange(width, **opts) + 1) / width - 1  # cell centres, align_corners=False
    ys = (2 * torch.arange(height, **opts) + 1) / height - 1
    y, x = torch.meshgrid(ys, xs, indexing="ij")
    base = torch.stack([x, y, torch.ones_like(x)], dim=-1)  # [height, width, 3]
    grid = torch.einsum("hwk,bjk->bhwj", base, theta)
    return F.grid_sample(images, grid, mode="bilinear", align_corners=False)


class TactileCNN(torch.nn.Module):
    """A CNN over each grasp's three finger images.

    Args:
        depth: number of conv layers; their widths are ``width_schedule[:depth]``.
        width_schedule: conv widths of the deepest network.
        hidden_channels: width of the head's hidden linear layer.
        head_activation: between the head's two linears (see :mod:`tactilegcn.models.gcn`).
        kernel_size: odd; padding ``kernel_size // 2`` keeps the image size.
        batch_norm: BatchNorm2d after each conv (the convs then have no bias).
        fill: ``"nearest"`` (Voronoi image) or ``"none"`` (one cell per electrode, zeros around).
        height, width: the image grid (:func:`~tactilegcn.data.tactile_image.grid_layout`).
        flip: in training, mirror each image left to right with probability 0.5.
        rotate_deg: in training, rotate each image by an angle uniform in
            ``[-rotate_deg, rotate_deg]`` degrees (bilinear, zeros outside); 0 turns it off.
        in_channels, num_nodes, num_classes: set by the trainer (3 fingers, 24 electrodes, 2).
    """

    def __init__(
        self,
        depth: int,
        width_schedule: Sequence[int],
        hidden_channels: int,
        head_activation: str | None = None,
        kernel_size: int = 3,
        batch_norm: bool = True,
        fill: str = "nearest",
        height: int = 12,
        width: int = 11,
        flip: bool = False,
        rotate_deg: float = 0.0,
        in_channels: int = 3,
        num_nodes: int = 24,
        num_classes: int = 2,
    ) -> None:
        super().__init__()
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f"kernel_size must be a positive odd int, got {kernel_size}")
        if rotate_deg < 0:
            raise ValueError(f"rotate_deg must be >= 0, got {rotate_deg}")
        self.depth = int(depth)
        self.widths = widths_for_depth(self.depth, tuple(width_schedule))
        self.in_channels, self.num_nodes = int(in_channels), int(num_nodes)
        self.hidden_channels, self.num_classes = int(hidden_channels), int(num_classes)
        self.head_activation, self._act = head_activation, head_activation_fn(head_activation)
        self.height, self.width, self.fill = int(height), int(width), fill
        self.flip, self.rotate_deg = bool(flip), float(rotate_deg)
        matrix = image_matrix(grid_layout(self.height, self.width), self.height, self.width, fill)
        if matrix.shape[1] != self.num_nodes:
            raise ValueError(f"the image layout has {matrix.shape[1]} electrodes, not {num_nodes}")
        self.register_buffer("image_matrix", torch.from_numpy(matrix))
        dims = (self.in_channels, *self.widths)
        pad = kernel_size // 2
        self.convs = torch.nn.ModuleList(
            torch.nn.Conv2d(dims[i], dims[i + 1], kernel_size, padding=pad, bias=not batch_norm)
            for i in range(self.depth)
        )
        self.norms = torch.nn.ModuleList(
            torch.nn.BatchNorm2d(w) if batch_norm else torch.nn.Identity() for w in self.widths
        )
        self.lin1 = torch.nn.Linear(self.widths[-1] * self.height * self.width, hidden_channels)
        self.lin2 = torch.nn.Linear(self.hidden_channels, self.num_classes)
        self.reset_parameters()

    @staticmethod
    def graph_operator(edge_index: Tensor, num_nodes: int) -> Tensor:
        """The identity [num_nodes, num_nodes]: the CNN reads no graph (contract only)."""
        return torch.eye(num_nodes)

    def reset_parameters(self, init: str = "glorot") -> None:
        """Conv kernels Glorot or He uniform (fans ``channels * kernel area``), conv biases zero,
        batch norm reset, the head's linears at the ``torch.nn.Linear`` default."""
        for conv in self.convs:
            area = conv.kernel_size[0] * conv.kernel_size[1]
            init_weight_(conv.weight, init, conv.in_channels * area, conv.out_channels * area)
            if conv.bias is not None:
                with torch.no_grad():
                    conv.bias.zero_()
        for norm in self.norms:
            if isinstance(norm, torch.nn.BatchNorm2d):
                norm.reset_parameters()
        self.lin1.reset_parameters()
        self.lin2.reset_parameters()

    def images(self, x: Tensor) -> Tensor:
        """Readings [B, 24, 3] to images [B, 3, height, width] (no augmentation)."""
        flat = torch.einsum("pn,bnc->bcp", self.image_matrix.to(x.dtype), x)
        return flat.reshape(x.shape[0], x.shape[2], self.height, self.width)

    def augment(self, images: Tensor) -> Tensor:
        """The training-time flips and rotations, drawn per sample from torch's generator."""
        batch = images.shape[0]
        if self.flip:
            mirror = torch.rand(batch, device=images.device) < 0.5
            images = torch.where(mirror[:, None, None, None], hflip(images), images)
        if self.rotate_deg > 0:
            u = torch.rand(batch, device=images.device, dtype=images.dtype)
            images = rotate(images, (2 * u - 1) * math.radians(self.rotate_deg))
        return images

    def embed(self, x: Tensor, op: Tensor | None = None) -> Tensor:
        """The head's hidden features [B, hidden_channels] (the member contract's ``embed``)."""
        h = self.images(x)
        if self.training:
            h = self.augment(h)
        for conv, norm in zip(self.convs, self.norms, strict=True):
            h = F.relu(norm(conv(h)))
        return self._act(self.lin1(h.flatten(1)))

    def classify(self, h: Tensor) -> Tensor:
        """Log-probabilities [B, num_classes] of hidden features ``h`` (:meth:`embed`)."""
        return F.log_softmax(self.lin2(h), dim=-1)

    def forward(self, x: Tensor, op: Tensor | None = None) -> Tensor:
        return self.classify(self.embed(x, op))
