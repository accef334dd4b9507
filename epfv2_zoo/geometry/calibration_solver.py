"""The refinement of a camera fit (:mod:`epfv2_zoo.geometry.calibration`): Levenberg-Marquardt on a robust loss.

Unknowns ``x = [params (P), rotvec (3), t (3)]`` (``camera_from_headset``, m); residuals: pixel errors ``(2N,)`` px and,
with depths, ``depth_weight_px_per_m`` times the camera-frame depth error ``(N,)``. Settings come from the fit's
:class:`~epfv2_zoo.geometry.calibration.FitConfig` (``bounds``, ``loss``, ``loss_scale_px``, ``depth_weight_px_per_m``,
``max_iterations``). All float64.

Jacobians are central differences with all perturbed parameter vectors projected in one batched call (the camera
models check their parameters with data-dependent branches, which rules out ``torch.func`` Jacobians). The problems
are tiny (a few hundred points, ~20 unknowns), so the fit solves its normal equations itself: multi-threaded BLAS on
such sizes only spins threads (scipy's ``least_squares`` was 5-10x slower on a shared machine for that reason).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from epfv2_zoo.geometry.calibration_init import INVALID_ERROR_PX, pixel_errors
from epfv2_zoo.geometry.cameras import CameraModel

Tensor = torch.Tensor


class Problem:
    """Residuals over ``x = [params (P), rotvec (3), t (3)]`` (numpy in, numpy out) and their LM solve."""

    def __init__(self, cls: type[CameraModel], points: Tensor, pixels: Tensor, depths: Tensor | None, config):
        self.cls, self.points, self.pixels, self.depths, self.config = cls, points, pixels, depths, config
        self.num_params = cls.num_params()

    def split(self, x: np.ndarray) -> tuple[Tensor, Tensor, Tensor]:
        """``x (..., P + 6)`` -> params ``(..., P)``, rotation ``(..., 3, 3)``, translation ``(..., 3)``."""
        x = np.asarray(x, dtype=np.float64)
        n = self.num_params
        rot = Rotation.from_rotvec(x[..., n:n + 3].reshape(-1, 3)).as_matrix().reshape(*x.shape[:-1], 3, 3)
        return torch.from_numpy(x[..., :n].copy()), torch.from_numpy(rot), torch.from_numpy(x[..., -3:].copy())

    def batch_residuals(self, xs: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Residuals ``(B, M)`` of ``B`` parameter vectors ``xs (B, P + 6)``, in one batched projection."""
        p, rot, t = self.split(xs)
        cam = self.points[keep] @ rot.transpose(-1, -2) + t.unsqueeze(-2)
        # The model's formula past its fold (widest domain): a point there keeps pulling the coefficients. Under the
        # model's own domain it would be invalid, a constant residual with zero gradient, never won back by the fit.
        domain = self.cls.widest_domain(p)
        uv, valid = self.cls.project(p, cam) if domain is None else self.cls.project(p, cam, domain=domain)
        if self.depths is None:
            valid = valid & (cam[..., 2] > 0)
        # A point outside even the widest domain contributes a constant (zero-gradient) residual.
        r = torch.where(valid.unsqueeze(-1), uv - self.pixels[keep],
                        torch.full_like(uv, INVALID_ERROR_PX / math.sqrt(2)))
        out = [r.flatten(-2)]
        if self.depths is not None:
            out.append(self.config.depth_weight_px_per_m * (cam[..., 2] - self.depths[keep]))
        return torch.cat(out, dim=-1).numpy()

    def residuals(self, x: np.ndarray, keep: np.ndarray) -> np.ndarray:
        return self.batch_residuals(x[None], keep)[0]

    def jacobian(self, x: np.ndarray, keep: np.ndarray) -> np.ndarray:
        """Central differences (one-sided at a bound), all perturbed vectors projected in one batch.

        Central, not forward: along Double Sphere's fx / xi / alpha valley the Jacobian's smallest singular
        value is ~1e-6 of its largest, below the truncation error of forward differences, which then stall
        the fit short of the optimum.
        """
        lo, hi = self.bounds()
        h = np.finfo(np.float64).eps ** (1 / 3) * np.maximum(1.0, np.abs(x))
        up = np.where(x + h <= hi, h, 0.0)
        down = np.where(x - h >= lo, h, 0.0)
        r = self.batch_residuals(np.concatenate([x[None] + np.diag(up), x[None] - np.diag(down)]), keep)
        n = x.shape[0]
        return ((r[:n] - r[n:]) / (up + down)[:, None]).T

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full(self.num_params + 6, -np.inf)
        hi = np.full(self.num_params + 6, np.inf)
        table = {n: (a, b) for n, a, b in self.config.bounds}
        for i, name in enumerate(self.cls.param_names):
            if name in ("fx", "fy"):
                lo[i] = 1.0
            if name in table:
                lo[i], hi[i] = table[name]
        return lo, hi

    def robust(self, r: np.ndarray) -> tuple[float, np.ndarray]:
        """Robust cost ``sum rho(r)`` (scipy's definitions, scale ``loss_scale_px``) and IRLS weights ``rho'``."""
        s2 = self.config.loss_scale_px ** 2
        z = r * r / s2
        loss = self.config.loss
        if loss == "soft_l1":
            return float(s2 * np.sum(2.0 * (np.sqrt(1.0 + z) - 1.0))), 1.0 / np.sqrt(1.0 + z)
        if loss == "huber":
            big = z > 1.0
            sz = np.sqrt(np.where(big, z, 1.0))
            return float(s2 * np.sum(np.where(big, 2.0 * sz - 1.0, z))), np.where(big, 1.0 / sz, 1.0)
        if loss == "cauchy":
            return float(s2 * np.sum(np.log1p(z))), 1.0 / (1.0 + z)
        if loss == "linear":
            return float(np.sum(r * r)), np.ones_like(r)
        raise ValueError(f"unknown loss {loss!r}; use soft_l1, huber, cauchy or linear")

    def solve(self, x0: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, float]:
        """Levenberg-Marquardt on the robust cost (IRLS weights), steps clipped to the bounds; ``(x, cost)``.

        Our own small LM rather than ``scipy.optimize.least_squares``: its trust-region SVD runs through
        multi-threaded BLAS, which on a loaded machine made a fit 5-10x slower for these tiny systems.
        """
        lo, hi = self.bounds()
        x = np.clip(x0, lo, hi)
        r = self.residuals(x, keep)
        cost, w = self.robust(r)
        lam = 1e-3
        for _ in range(self.config.max_iterations):
            jac = self.jacobian(x, keep)
            a = jac.T @ (w[:, None] * jac)
            g = jac.T @ (w * r)
            # Active set: a variable at a bound whose descent direction leaves the box stays fixed.
            free = ~(((x <= lo) & (g > 0)) | ((x >= hi) & (g < 0)))
            # Jacobi scaling: Double Sphere's fx / xi / alpha valley makes J^T J badly conditioned, and an
            # unscaled damping term would swamp the valley direction.
            scale = np.sqrt(np.maximum(np.diag(a)[free], 1e-300))
            a_free = a[np.ix_(free, free)] / np.outer(scale, scale)
            g_free = g[free] / scale
            eye = np.eye(int(free.sum()))
            while True:
                step = np.zeros_like(x)
                try:
                    step[free] = np.linalg.solve(a_free + lam * eye, -g_free) / scale
                except np.linalg.LinAlgError:
                    pass
                x_new = np.clip(x + step, lo, hi)
                r_new = self.residuals(x_new, keep)
                cost_new, w_new = self.robust(r_new)
                if cost_new < cost:
                    break
                lam *= 4.0
                if lam > 1e10:
                    return x, cost
            converged = cost - cost_new <= 1e-12 * max(cost, 1e-30) or np.all(np.abs(x_new - x) <= 1e-12 * (
                1.0 + np.abs(x))) or self._exact(r, r_new)
            x, r, cost, w = x_new, r_new, cost_new, w_new
            lam = max(lam / 3.0, 1e-15)
            if converged:
                break
        return x, cost

    def _exact(self, r: np.ndarray, r_new: np.ndarray) -> bool:
        """Whether a step from residuals ``r`` to ``r_new`` ends a near-exact fit (``FitConfig.exact_rms_px``)."""
        limit = self.config.exact_rms_px
        rms, rms_new = math.sqrt(np.mean(r * r)), math.sqrt(np.mean(r_new * r_new))
        return limit > 0 and rms_new < limit and rms - rms_new < 1e-3 * limit

    def errors(self, x: np.ndarray, widest: bool = True) -> tuple[Tensor, Tensor]:
        """Errors ``(N,)`` px and validity ``(N,)`` of every point at ``x`` (:func:`pixel_errors`; the objective's
        widest domain by default)."""
        p, rot, t = self.split(x)
        return pixel_errors(self.cls, p, rot, t, self.points, self.pixels, self.depths is not None, widest=widest)
