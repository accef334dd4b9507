"""Tests of the losses: position MSE, Student-t NLL (vs scipy), jerk, schedules, Eq. 12, ALS distillation,
and the Cholesky / soft-detach helpers they use."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_t

from epfv2_zoo.layers.cholesky import (
    cholesky_from_params,
    covariance_from_cholesky,
    params_from_cholesky,
    soft_detach,
)
from epfv2_zoo.losses import (
    EPFv2LossConfig,
    ScheduleConfig,
    als_objective,
    cosine_weight,
    epfv2_loss,
    jerk_loss,
    l2_per_joint,
    log_cholesky_vector,
    mse_position,
    soft_detach_schedule,
    student_t_log_normalizer,
    student_t_nll,
    student_t_nll_full,
    uncertainty_distillation,
)


def random_chol(*shape: int, dtype=torch.float64) -> torch.Tensor:
    return cholesky_from_params(torch.randn(*shape, 6, dtype=dtype))


# ---------------------------------------------------------------- Cholesky and soft detach


def test_cholesky_from_params_structure_and_roundtrip():
    s = torch.randn(4, 5, 6, dtype=torch.float64) * 3
    chol = cholesky_from_params(s)
    assert chol.shape == (4, 5, 3, 3)
    assert torch.equal(torch.triu(chol, diagonal=1), torch.zeros_like(chol))
    assert (torch.diagonal(chol, dim1=-2, dim2=-1) > 0).all()
    sigma = covariance_from_cholesky(chol)
    torch.testing.assert_close(torch.linalg.cholesky(sigma), chol)  # LAPACK recovers the same factor
    torch.testing.assert_close(params_from_cholesky(chol), s)
    big = cholesky_from_params(torch.full((6,), 1e4))
    assert torch.isfinite(big).all() and math.isclose(big[0, 0].item(), 1e4, rel_tol=1e-6)
    tiny = cholesky_from_params(torch.full((6,), -1e4))
    assert (torch.diagonal(tiny) >= 1e-4).all()
    with pytest.raises(ValueError):
        cholesky_from_params(torch.zeros(3, 5))


def test_soft_detach_scales_gradient_only():
    for alpha in (0.0, 0.3, 1.0):
        x = torch.randn(5, requires_grad=True)
        y = soft_detach(x, alpha)
        torch.testing.assert_close(y, x.detach())
        (2.0 * y + x).sum().backward()  # the "+ x" keeps a path when alpha = 1
        torch.testing.assert_close(x.grad, torch.full((5,), 2.0 * (1.0 - alpha) + 1.0))
    with pytest.raises(ValueError):
        soft_detach(x, -0.1)


# ---------------------------------------------------------------- position


def test_mse_position_definition_and_mask():
    pred, target = torch.randn(2, 3, 4, 3), torch.randn(2, 3, 4, 3)
    torch.testing.assert_close(mse_position(pred, target), 3 * torch.nn.functional.mse_loss(pred, target))
    torch.testing.assert_close(l2_per_joint(pred, target), (pred - target).norm(dim=-1))
    mask = torch.rand(2, 3, 4) > 0.5
    target_nan = target.clone()
    target_nan[~mask] = float("nan")  # labels of invalid joints may be garbage
    pred.requires_grad_(True)
    value = mse_position(pred, target_nan, mask)
    expected = ((pred - target).square().sum(-1)[mask]).mean()
    torch.testing.assert_close(value, expected)
    value.backward()
    assert torch.isfinite(pred.grad).all() and (pred.grad[~mask] == 0).all()
    none = mse_position(pred, target, torch.zeros(2, 3, 4, dtype=torch.bool))
    assert none.item() == 0.0 and none.requires_grad
    with pytest.raises(ValueError):
        mse_position(pred, target[..., :2])
    with pytest.raises(ValueError):
        mse_position(pred, target, mask[..., :3])


# ---------------------------------------------------------------- Student-t NLL


@pytest.mark.parametrize("nu", [1.5, 4.0, 30.0])
def test_student_t_matches_scipy_multivariate_t(nu):
    j = 6
    pred = torch.randn(j, 3, dtype=torch.float64)
    target = pred + 0.5 * torch.randn(j, 3, dtype=torch.float64)
    chol = random_chol(j)
    sigma = covariance_from_cholesky(chol)
    logpdf = np.array([multivariate_t.logpdf(target[i].numpy(), loc=pred[i].numpy(), shape=sigma[i].numpy(), df=nu)
                       for i in range(j)])
    full = student_t_nll_full(pred, target, chol, nu=nu, reduction="none").numpy()
    np.testing.assert_allclose(full, -logpdf, rtol=1e-10, atol=1e-10)
    ours = student_t_nll(pred, target, chol, nu=nu, reduction="none").numpy()
    np.testing.assert_allclose(np.diff(ours), np.diff(-logpdf), rtol=1e-10, atol=1e-10)  # same up to a constant
    np.testing.assert_allclose(full - ours, student_t_log_normalizer(nu), rtol=1e-12)
    torch.testing.assert_close(student_t_nll(pred, target, chol, nu=nu), torch.tensor(ours.mean(), dtype=torch.float64))
    torch.testing.assert_close(student_t_nll(pred, target, chol, nu=nu, reduction="sum"),
                               torch.tensor(ours.sum(), dtype=torch.float64))


def test_student_t_gradcheck_float64():
    pred = torch.randn(2, 4, 3, dtype=torch.float64, requires_grad=True)
    target = pred.detach() + torch.randn(2, 4, 3, dtype=torch.float64)
    target[0, 0] = pred.detach()[0, 0] + 20.0  # r > 1 branch of the stable log1p
    target[1, 1] = pred.detach()[1, 1] + 1e-3  # r < 1 branch
    s = torch.randn(2, 4, 6, dtype=torch.float64, requires_grad=True)
    mask = torch.tensor([[1.0, 1.0, 0.0, 1.0], [1.0, 0.5, 1.0, 1.0]], dtype=torch.float64)

    def f(p, params):
        return student_t_nll(p, target, cholesky_from_params(params), nu=4.0, mask=mask)

    assert torch.autograd.gradcheck(f, (pred, s))
    assert torch.autograd.gradcheck(lambda p: student_t_nll(p, target, cholesky_from_params(s.detach()), nu=2.5,
                                                            reduction="none"), (pred,))


def test_student_t_numerically_safe_float32():
    cases = {
        "huge residual": (1e6, 1.0),
        "tiny variance": (1.0, 1e-8),
        "huge residual, tiny variance": (1e6, 1e-8),
        "huge variance": (1e-3, 1e4),
        "zero residual": (0.0, 1.0),
    }
    for name, (residual, variance) in cases.items():
        pred = torch.zeros(2, 3, requires_grad=True)
        target = torch.full((2, 3), residual)
        chol = (math.sqrt(variance) * torch.eye(3)).expand(2, 3, 3).clone().requires_grad_(True)
        value = student_t_nll(pred, target, chol, nu=4.0)
        value.backward()
        assert torch.isfinite(value), name
        assert torch.isfinite(pred.grad).all() and torch.isfinite(chol.grad).all(), name
        m = 3 * residual**2 / variance
        expected = 3.5 * math.log1p(m / 4.0) + 1.5 * math.log(variance)
        assert math.isclose(value.item(), expected, rel_tol=1e-4, abs_tol=1e-3), (name, value.item(), expected)
    zero_diag = torch.zeros(1, 3, 3)
    assert torch.isfinite(student_t_nll(torch.zeros(1, 3), torch.ones(1, 3), zero_diag))  # diagonal is clamped


def test_student_t_mask_and_validation():
    pred, target, chol = torch.randn(3, 5, 3), torch.randn(3, 5, 3), random_chol(3, 5, dtype=torch.float32)
    mask = torch.rand(3, 5) > 0.4
    per_joint = student_t_nll(pred, target, chol, reduction="none")
    torch.testing.assert_close(student_t_nll(pred, target, chol, mask=mask), per_joint[mask].mean())
    target_nan = target.clone()
    target_nan[~mask] = float("nan")
    torch.testing.assert_close(student_t_nll(pred, target_nan, chol, mask=mask), per_joint[mask].mean())
    with pytest.raises(ValueError):
        student_t_nll(pred, target, chol[..., :2, :2])
    with pytest.raises(ValueError):
        student_t_nll(pred, target, chol, nu=0.0)
    with pytest.raises(ValueError):
        student_t_nll(pred, target, chol, reduction="max")


# ---------------------------------------------------------------- jerk


def _motion(coeffs: list[float], t: int = 10, j: int = 2) -> torch.Tensor:
    time = torch.arange(t, dtype=torch.float64)
    traj = sum(c * time**k for k, c in enumerate(coeffs))
    return traj[None, :, None, None].expand(1, t, j, 3) * torch.tensor([1.0, -2.0, 0.5], dtype=torch.float64)


def test_jerk_zero_up_to_constant_acceleration():
    assert jerk_loss(_motion([3.0])).item() == 0.0  # static
    assert abs(jerk_loss(_motion([1.0, 0.7])).item()) < 1e-20  # constant velocity
    assert abs(jerk_loss(_motion([1.0, 0.7, -0.3])).item()) < 1e-18  # constant acceleration
    # p = t^3 has jerk 6 per unit coefficient: squared norm 36 * (1 + 4 + 0.25).
    assert math.isclose(jerk_loss(_motion([0.0, 0.0, 0.0, 1.0])).item(), 36 * 5.25, rel_tol=1e-12)


def test_jerk_masks_short_sequences_and_target():
    pred = torch.randn(2, 8, 3, 3, dtype=torch.float64, requires_grad=True)
    short = jerk_loss(pred[:, :3])
    assert short.item() == 0.0 and short.requires_grad
    frame_valid = torch.ones(2, 8, dtype=torch.bool)
    frame_valid[0, 4] = False
    corrupted = pred.detach().clone()
    corrupted[0, 4] = 1e6
    # A frame only enters windows that contain it; with it invalid, corrupting it changes nothing.
    torch.testing.assert_close(jerk_loss(corrupted, frame_valid=frame_valid), jerk_loss(pred, frame_valid=frame_valid))
    third = pred[:, 3:] - 3 * pred[:, 2:-1] + 3 * pred[:, 1:-2] - pred[:, :-3]
    keep = torch.ones(2, 5, 3, dtype=torch.bool)
    keep[0, 1:5] = False  # windows starting at 1..4 contain frame 4
    torch.testing.assert_close(jerk_loss(pred, frame_valid=frame_valid), third.square().sum(-1)[keep].mean())
    joint_mask = torch.ones(2, 8, 3, dtype=torch.bool)
    joint_mask[1, 0, 2] = False
    keep_j = torch.ones(2, 5, 3, dtype=torch.bool)
    keep_j[1, 0, 2] = False
    torch.testing.assert_close(jerk_loss(pred, joint_mask=joint_mask), third.square().sum(-1)[keep_j].mean())
    assert jerk_loss(pred, target=pred.detach()).item() == 0.0
    with pytest.raises(ValueError):
        jerk_loss(pred, frame_valid=frame_valid[:, :7])


# ---------------------------------------------------------------- schedules


def test_schedules_endpoints_and_shape():
    assert cosine_weight(0, 100) == 1.0
    assert cosine_weight(100, 100) == 0.0 and cosine_weight(250, 100) == 0.0 and cosine_weight(-5, 100) == 1.0
    assert math.isclose(cosine_weight(50, 100), 0.5)
    assert math.isclose(cosine_weight(25, 100, start=0.2, end=1.0), 1.0 - 0.8 * (0.5 * (1 + math.cos(math.pi / 4))))
    values = [cosine_weight(s, 100) for s in range(101)]
    assert all(a >= b for a, b in zip(values, values[1:]))  # monotone
    assert soft_detach_schedule(0, 100, hold_steps=20) == 1.0 and soft_detach_schedule(20, 100, hold_steps=20) == 1.0
    assert math.isclose(soft_detach_schedule(60, 100, hold_steps=20), 0.5)
    assert soft_detach_schedule(100, 100, hold_steps=20) == 0.0
    cfg = ScheduleConfig(total_steps=10, detach_end=0.2)
    assert cfg.w_d(0) == 1.0 and cfg.w_d(10) == 0.0 and math.isclose(cfg.detach_alpha(10), 0.2)
    with pytest.raises(ValueError):
        cosine_weight(1, 0)
    with pytest.raises(ValueError):
        ScheduleConfig(total_steps=10, detach_hold_steps=10)


# ---------------------------------------------------------------- Eq. 12


def _batch(b=2, t=6, j=4):
    target = torch.randn(b, t, j, 3, dtype=torch.float64)
    proposal = (target + 0.3 * torch.randn_like(target)).requires_grad_(True)
    refined = (target + 0.1 * torch.randn_like(target)).requires_grad_(True)
    s = torch.randn(b, t, j, 6, dtype=torch.float64, requires_grad=True)
    mask = torch.rand(b, t, j) > 0.2
    return proposal, refined, s, target, mask


def test_epfv2_loss_equation_12_term_by_term():
    proposal, refined, s, target, mask = _batch()
    chol = cholesky_from_params(s)
    cfg = EPFv2LossConfig(lambda_pos=1.3, lambda_jerk=0.8, nu=5.0)
    w_d = 0.3
    out = epfv2_loss(proposal, refined, chol, target, mask, w_d, cfg)
    mse_r, mse_p = mse_position(refined, target, mask), mse_position(proposal, target, mask)
    nll = student_t_nll(refined, target, chol, nu=5.0, mask=mask)
    jerk_r, jerk_p = jerk_loss(refined, joint_mask=mask), jerk_loss(proposal, joint_mask=mask)
    expected = 1.3 * w_d * mse_r + 1.3 * (1 - w_d) * nll + 1.3 * mse_p + 0.8 * jerk_r + 0.8 * jerk_p
    torch.testing.assert_close(out.total, expected)
    for key, value in {"mse_refined": mse_r, "nll_refined": nll, "mse_proposal": mse_p,
                       "jerk_refined": jerk_r, "jerk_proposal": jerk_p}.items():
        torch.testing.assert_close(out.terms[key], value)
    assert out.weights == pytest.approx({"mse_refined": 1.3 * 0.3, "nll_refined": 1.3 * 0.7, "mse_proposal": 1.3,
                                         "jerk_refined": 0.8, "jerk_proposal": 0.8})
    assert EPFv2LossConfig().lambda_pos == 1.0 and EPFv2LossConfig().lambda_jerk == 0.8  # paper values
    # At w_d = 1 the NLL weight is zero: no gradient reaches the uncertainty parameters.
    epfv2_loss(proposal, refined, cholesky_from_params(s), target, mask, 1.0, cfg).total.backward()
    assert s.grad is not None and torch.count_nonzero(s.grad) == 0


def test_epfv2_loss_without_uncertainty():
    proposal, refined, _, target, mask = _batch()
    cfg = EPFv2LossConfig(use_uncertainty=False)
    out = epfv2_loss(proposal, refined, None, target, mask, w_d=0.2, cfg=cfg)
    assert "nll_refined" not in out.terms and out.weights["mse_refined"] == 1.0
    expected = (mse_position(refined, target, mask) + mse_position(proposal, target, mask)
                + 0.8 * jerk_loss(refined, joint_mask=mask) + 0.8 * jerk_loss(proposal, joint_mask=mask))
    torch.testing.assert_close(out.total, expected)
    with pytest.raises(ValueError):
        epfv2_loss(proposal, refined, None, target, mask, 0.5, EPFv2LossConfig())
    with pytest.raises(ValueError):
        epfv2_loss(proposal, refined, None, target, mask, 1.5, cfg)


# ---------------------------------------------------------------- ALS


def test_uncertainty_distillation_representations():
    student = torch.randn(2, 5, 6, requires_grad=True)
    teacher = torch.randn(2, 5, 6, requires_grad=True)
    raw = uncertainty_distillation(student, teacher)
    torch.testing.assert_close(raw, torch.nn.functional.mse_loss(student, teacher))
    raw.backward()
    assert teacher.grad is None and student.grad is not None  # the teacher is a fixed target
    mask = torch.tensor([[1, 1, 0, 0, 1], [0, 1, 1, 1, 1]], dtype=torch.bool)
    torch.testing.assert_close(uncertainty_distillation(student, teacher, mask),
                               (student - teacher).square().mean(-1)[mask].mean())
    from_params = uncertainty_distillation(student, teacher, representation="log_cholesky")
    from_chol = uncertainty_distillation(cholesky_from_params(student), cholesky_from_params(teacher),
                                         representation="log_cholesky")
    torch.testing.assert_close(from_params, from_chol)
    chol = cholesky_from_params(student)
    vec = log_cholesky_vector(chol)
    torch.testing.assert_close(vec[..., :3], torch.diagonal(chol, dim1=-2, dim2=-1).log())
    torch.testing.assert_close(vec[..., 3:], student[..., 3:])
    assert uncertainty_distillation(student, student.detach()).item() == 0.0
    with pytest.raises(ValueError):
        uncertainty_distillation(chol, chol)  # 'raw' needs 6-vectors
    with pytest.raises(ValueError):
        uncertainty_distillation(student, teacher[:, :4])


def test_als_objective_weights():
    l_l, l_u, l_c = torch.tensor(2.0), torch.tensor(4.0), torch.tensor(10.0)
    assert als_objective(l_l, l_u, l_c).item() == pytest.approx(2.0 + 0.5 * 4.0 + 0.1 * 10.0)
    assert als_objective(l_l, l_u, l_c, lambda_1=1.0, lambda_2=0.0).item() == pytest.approx(6.0)
    with pytest.raises(ValueError):
        als_objective(l_l, l_u, l_c, lambda_1=-1.0)
