"""ResNet-18-style heightmap encoder (thesis §3.3.3): 1-channel heightmap -> (w_id, w_exp).

Structure as ResNet-18 (He et al. 2016): 7x7/2 stem conv + 3x3/2 max-pool, four stages of two
BasicBlocks each (stride 1, 2, 2, 2), global average pool, then three fully-connected
layers regressing the concatenated code. ``width`` is the channel count of the first stage
(64 in the original ResNet-18); the stages use width x (1, 2, 4, 8) channels. With the CPU
budget of this project the default is width 32, so the pooled feature is 256-dimensional,
which is the feature size the thesis names; ``input_pool`` > 1 average-pools the heightmap
first (a CPU-budget reduction of the effective input resolution).
"""

from __future__ import annotations

import torch
from torch import nn


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        idt = x if self.down is None else self.down(x)
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.relu(y + idt)


class HeightmapEncoder(nn.Module):
    """(B, 1, R, R) heightmap in [0, 1] -> (w_id (B, d_id), w_exp (B, d_exp))."""

    def __init__(self, *, d_id: int, d_exp: int, width: int = 32, hidden: int = 256, input_pool: int = 1) -> None:
        super().__init__()
        self.d_id = d_id
        self.d_exp = d_exp
        self.width = width
        self.hidden = hidden
        self.input_pool = input_pool
        w = width
        # optional average-pool of the input (e.g. 2: a 128^2 heightmap is processed at 64^2)
        self.pre = nn.AvgPool2d(input_pool) if input_pool > 1 else nn.Identity()
        self.stem = nn.Sequential(
            nn.Conv2d(1, w, 7, 2, 3, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        chans = [w, 2 * w, 4 * w, 8 * w]
        layers = []
        cin = w
        for i, c in enumerate(chans):
            stride = 1 if i == 0 else 2
            layers += [BasicBlock(cin, c, stride), BasicBlock(c, c, 1)]
            cin = c
        self.stages = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.head = nn.Sequential(
            nn.Linear(cin, hidden), nn.ReLU(inplace=True),
            nn.Linear(hidden, hidden), nn.ReLU(inplace=True),
            nn.Linear(hidden, d_id + d_exp),
        )
        # code normalisation: the head predicts standardised codes; these buffers map them
        # back to the decoder's code space (set from the HOSVD training codes).
        self.register_buffer("code_mean", torch.zeros(d_id + d_exp))
        self.register_buffer("code_std", torch.ones(d_id + d_exp))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        for blk in self.stages:
            nn.init.zeros_(blk.bn2.weight)  # zero-init residual: stable start
        # small (not zero) last layer: zero codes are a saddle of the bilinear decoder
        with torch.no_grad():
            self.head[-1].weight.mul_(0.1)
        nn.init.zeros_(self.head[-1].bias)

    @torch.no_grad()
    def set_code_stats(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        self.code_mean.copy_(mean)
        self.code_std.copy_(torch.clamp(std, min=1e-6))

    def forward(self, heightmap: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.pool(self.stages(self.stem(self.pre(heightmap)))).flatten(1)
        z = self.head(f.float()) * self.code_std + self.code_mean
        return z[:, : self.d_id], z[:, self.d_id :]
