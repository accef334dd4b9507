"""``PoseMetrics``: the benchmark metrics of one evaluation in a single container with a flat report.

``update(pred, target, joint_valid=None, frame_valid=None, chol=None)`` feeds every member metric
(shapes and units as in ``epfv2_zoo.metrics.functional``: ``(B, T, J, 3)`` metres, bool masks,
``chol (B, T, J, 3, 3)``); compute() returns a flat ``dict[str, Tensor | float]``:

    "mpjpe", "mpjve", "pa_mpjpe"          in ``units`` (MPJVE per frame), when enabled
    "mpjpe/<part>"                         one per part group, in ``units``
    "pck3d", "pck3d_auc"                   fractions in [0, 1], when ``pck=True``
    "uncertainty/nll", "uncertainty/coverage_<k>sigma", "uncertainty/coverage_<k>sigma_expected"
                                           when ``uncertainty=True`` (then ``chol`` is required)

It is an ``nn.Module`` of torchmetrics ``Metric`` children (moves with ``.to(device)``, syncs under
DDP through each child's compute()). It is not a ``MetricCollection``: that class would name
dict-valued results ``<metric>_<key>`` and may merge states across members (compute groups).
Defaults (units "cm", MPJPE + MPJVE + per-part) follow the EgoBody3M benchmark of the EPFv2 paper
(Table 1); Ego4View uses ``units="mm", mpjve=False, pa_mpjpe=True, pck=True``.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from epfv2_zoo.losses.student_t import DEFAULT_NU
import epfv2_zoo.metrics.functional as F
from epfv2_zoo.metrics.pose import MPJPE, MPJVE, PAMPJPE, PCK3D, PerPartMPJPE, Units, unit_scale
from epfv2_zoo.metrics.uncertainty import UncertaintyCalibration

Tensor = torch.Tensor


class PoseMetrics(nn.Module):
    """Container of MPJPE, MPJVE, PA-MPJPE, per-part MPJPE, PCK3D and uncertainty calibration.

    Args:
        groups: part groups ``{name: joint indices}`` or ``(name, indices)`` pairs; empty = no per-part.
        units: "cm" (EgoBody3M), "mm" (Ego4View) or "m" for the length metrics.
        mpjve, pa_mpjpe, pck, uncertainty: which optional metrics to include.
        nu: Student-t degrees of freedom of the uncertainty NLL.
    """

    def __init__(self, groups: F.PartGroups = (), units: Units = "cm", mpjve: bool = True, pa_mpjpe: bool = False,
                 pck: bool = False, uncertainty: bool = False, nu: float = DEFAULT_NU) -> None:
        super().__init__()
        unit_scale(units)
        self.units = units
        self.groups = F.normalize_part_groups(groups)
        members: dict[str, nn.Module] = {"mpjpe": MPJPE(units)}
        if mpjve:
            members["mpjve"] = MPJVE(units)
        if pa_mpjpe:
            members["pa_mpjpe"] = PAMPJPE(units)
        if self.groups:
            members["per_part"] = PerPartMPJPE(self.groups, units)
        if pck:
            members["pck3d"] = PCK3D()
        self.uncertainty = uncertainty
        if uncertainty:
            members["uncertainty"] = UncertaintyCalibration(nu=nu)
        self.metrics = nn.ModuleDict(members)

    @classmethod
    def from_skeleton(cls, skeleton: Any, **kwargs: Any) -> "PoseMetrics":
        """Build with ``skeleton.part_groups`` (a mapping or ``(name, indices)`` pairs, e.g.
        ``epfv2_zoo.body.EGOBODY3M_SKELETON``); other keyword arguments as ``__init__``."""
        groups = getattr(skeleton, "part_groups", None)
        if groups is None:
            raise ValueError(f"{type(skeleton).__name__} has no part_groups attribute")
        return cls(groups=groups, **kwargs)

    def update(self, pred: Tensor, target: Tensor, joint_valid: Tensor | None = None,
               frame_valid: Tensor | None = None, chol: Tensor | None = None) -> None:
        """Feed one batch to every member: ``(B, T, J, 3)`` m, bool masks, ``chol (B, T, J, 3, 3)``."""
        if self.uncertainty and chol is None:
            raise ValueError("PoseMetrics(uncertainty=True).update needs chol (B, T, J, 3, 3)")
        for name, metric in self.metrics.items():
            if name == "uncertainty":
                metric.update(pred, target, chol, joint_valid, frame_valid)
            else:
                metric.update(pred, target, joint_valid, frame_valid)

    def compute(self) -> dict[str, Tensor | float]:
        """Flat report (keys in the module docstring); ValueError if a member saw no valid joint."""
        out: dict[str, Tensor | float] = {}
        for name, metric in self.metrics.items():
            value = metric.compute()
            if name == "per_part":
                out.update({f"mpjpe/{part}": v for part, v in value.items()})
            elif name == "pck3d":
                out.update({"pck3d": value["pck3d"], "pck3d_auc": value["auc"]})
            elif name == "uncertainty":
                out.update({f"uncertainty/{k}": v for k, v in value.items()})
            else:
                out[name] = value
        return out

    def reset(self) -> None:
        """Reset every member's state."""
        for metric in self.metrics.values():
            metric.reset()
