"""2D reprojection error of the proposal: how far the proposal stage's joints, projected into every view, land from
the labelled 2D joints (pixels). The refinement stage conditions on exactly these projections (Eq. 8), so this is the
number that says whether that conditioning can help."""

from __future__ import annotations

from typing import Any

import torch
from torchmetrics import Metric

from epfv2_zoo.metrics.pose import accumulate

Tensor = torch.Tensor


class ProposalReprojectionError(Metric):
    """Mean pixel distance between projected proposal joints and 2D labels, over joints that are labelled visible,
    whose projection is valid, and whose 3D label and frame count (``sum / count`` states: exact under DDP)."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_state("total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pixels: Tensor, valid: Tensor, target: Tensor, visible: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None) -> None:
        """``pixels``/``target (B, T, V, J, 2)`` px, ``valid``/``visible (B, T, V, J)`` bool, ``joint_valid (B, T, J)``
        and ``frame_valid (B, T)`` bool masks (None = all)."""
        mask = valid & visible
        if joint_valid is not None:
            mask = mask & joint_valid[:, :, None]
        if frame_valid is not None:
            mask = mask & frame_valid[:, :, None, None]
        err = (pixels.double() - target.double()).norm(dim=-1)
        accumulate(self, total=torch.where(mask, err, 0.0).sum(), count=mask.sum())

    @property
    def has_data(self) -> bool:
        return bool(self.count > 0)

    def compute(self) -> Tensor:
        """Mean error in pixels; NaN when nothing was visible (check :attr:`has_data`)."""
        return self.total / self.count.clamp_min(1) if self.has_data else torch.tensor(float("nan"))
