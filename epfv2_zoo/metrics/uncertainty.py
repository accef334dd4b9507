"""torchmetrics ``Metric`` for the quality of per-joint 3D uncertainty (Cholesky-factored covariances).

Conventions: ``update(pred, target, chol, joint_valid=None, frame_valid=None)`` with ``pred``/``target
(B, T, J, 3)`` metres, ``chol (B, T, J, 3, 3)`` lower-triangular Cholesky factors of each joint's
covariance (metres; positive diagonal at valid joints), masks as in ``epfv2_zoo.metrics.functional``.
States are sums and counts with ``dist_reduce_fx="sum"`` (exact under DDP up to summation order).

compute() returns a flat dict:

* ``nll``: mean exact Student-t negative log-density ``-log t_nu(target; pred, L L^T)`` in nats for
  positions in metres (``epfv2_zoo.losses.student_t``, normalising constant included; nu = 4 default).
* ``coverage_{k}sigma``: observed fraction of valid joints whose ground truth lies inside the k-sigma
  ellipsoid of ``N(pred, L L^T)`` (squared Mahalanobis distance <= k^2), and
  ``coverage_{k}sigma_expected``: the Gaussian expectation ``chi2.cdf(k^2, 3)`` (0.199 for k = 1,
  0.739 for k = 2). Observed < expected: over-confident; observed > expected: under-confident.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torchmetrics import Metric

from epfv2_zoo.losses.student_t import DEFAULT_NU
import epfv2_zoo.metrics.functional as F
from epfv2_zoo.metrics.pose import accumulate, as_float64

Tensor = torch.Tensor


class UncertaintyCalibration(Metric):
    """Student-t NLL and k-sigma ellipsoid coverage against the chi-square expectation.

    Args:
        ks: sigma multiples of the ellipsoids (default 1 and 2).
        nu: Student-t degrees of freedom of the NLL (> 0).
    """

    is_differentiable = False
    higher_is_better = None
    full_state_update = False

    def __init__(self, ks: Sequence[float] = (1.0, 2.0), nu: float = DEFAULT_NU, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.ks = tuple(float(k) for k in ks)
        if not self.ks or min(self.ks) <= 0:
            raise ValueError(f"ks must be non-empty positive sigma multiples, got {ks}")
        if not nu > 0:
            raise ValueError(f"nu must be positive, got {nu}")
        self.nu = float(nu)
        self.add_state("nll_total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("inside", default=torch.zeros(len(self.ks), dtype=torch.int64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: Tensor, target: Tensor, chol: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None) -> None:
        """Accumulate one batch: ``pred``/``target (B, T, J, 3)`` m, ``chol (B, T, J, 3, 3)``, bool masks."""
        nll_total, inside, count = F.calibration_sum_count(*as_float64(pred, target, chol), self.ks, self.nu,
                                                           joint_valid, frame_valid)
        accumulate(self, nll_total=nll_total, inside=inside, count=count)

    def compute(self) -> dict[str, Tensor | float]:
        """``{"nll", "coverage_{k}sigma", "coverage_{k}sigma_expected", ...}``; ValueError if nothing valid."""
        return F.calibration_report(self.nll_total, self.inside, self.count, self.ks)
