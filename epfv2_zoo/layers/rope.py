"""Rotary position embedding (RoPE, Su et al., RoFormer) over the last (head) dimension.

Convention ("rotate-half", as in GPT-NeoX / Llama): the head dim ``D`` (even) is split into halves
``x = [x1, x2]``; channel ``i < D/2`` of the first half and channel ``i`` of the second half form the
complex pair ``x1_i + 1j * x2_i``, rotated by the angle ``position * base ** (-2 i / D)``:

    rope(x, p) = x * cos(p * theta) + rotate_half(x) * sin(p * theta),   rotate_half([x1, x2]) = [-x2, x1]

so ``<rope(q, m), rope(k, n)>`` depends on positions only through ``m - n``. Positions are plain
numbers (frame indices); any float or integer tensor that broadcasts against ``x.shape[:-1]``.
Only elementwise ops, ``roll`` and slicing are used, so it exports to ONNX.

``rotate_half(x) * sin`` is computed as ``roll(x, D/2) * [-sin, sin]`` (the same products, sign moved onto the
table): one op instead of four. :meth:`RotaryEmbedding.relative_rotations` caches, per dtype and device, the
rotations of a window's slot offsets as one matrix built from the same tables, so the temporal attention pays no
trigonometry per call and rotates its query with one matmul.
"""

from __future__ import annotations

import torch
from torch import nn

from epfv2_zoo.geometry.shapes import broadcast_shape

Tensor = torch.Tensor


def is_exporting() -> bool:
    """True while tracing / exporting to ONNX. The layers skip their Python shape checks then: the
    traced graph fixes the shapes anyway and the checks would only emit TracerWarnings."""
    return torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()


def rope_inverse_frequencies(head_dim: int, base: float = 10000.0, device=None) -> Tensor:
    """The ``(head_dim // 2,)`` float32 angular frequencies ``base ** (-2 i / head_dim)``."""
    if head_dim < 2 or head_dim % 2 != 0:
        raise ValueError(f"RoPE needs an even head_dim >= 2, got {head_dim}")
    if base <= 0:
        raise ValueError(f"RoPE base must be positive, got {base}")
    exponents = torch.arange(0, head_dim, 2, dtype=torch.float32, device=device) / head_dim
    return base ** (-exponents)


def rope_tables(positions: Tensor, inv_freq: Tensor, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
    """``(cos, signed_sin)``, each ``(*positions.shape, D)`` in ``dtype``: ``cos(p theta)`` and ``[-sin, sin](p theta)``
    (the sign of :func:`rotate_with`'s ``roll``), angles computed in ``inv_freq``'s dtype (float32 at least)."""
    angles = positions.to(inv_freq.dtype).unsqueeze(-1) * inv_freq  # (..., D/2)
    sin = angles.sin()
    return torch.cat((angles, angles), dim=-1).cos().to(dtype), torch.cat((-sin, sin), dim=-1).to(dtype)


def rotate_with(x: Tensor, cos: Tensor, signed_sin: Tensor) -> Tensor:
    """``x * cos + rotate_half(x) * sin`` with tables from :func:`rope_tables` (broadcasting against ``x``)."""
    return x * cos + torch.roll(x, x.shape[-1] // 2, dims=-1) * signed_sin


def apply_rope(x: Tensor, positions: Tensor, inv_freq: Tensor) -> Tensor:
    """Rotate ``x (..., T, D)`` by ``positions`` (broadcasting against ``x.shape[:-1]``, e.g. ``(T,)``).

    ``inv_freq`` is ``(D // 2,)`` from :func:`rope_inverse_frequencies`. Returns the same shape and
    dtype as ``x``. For per-batch positions of shape ``(B, T)`` and ``x (B, H, T, D)`` pass
    ``positions[:, None, :]``.
    """
    if is_exporting():
        pass  # shapes are fixed by the traced graph; skip the checks (they would only warn)
    elif x.shape[-1] != 2 * inv_freq.shape[-1]:
        raise ValueError(f"x last dim {x.shape[-1]} != 2 * len(inv_freq) = {2 * inv_freq.shape[-1]}")
    else:
        try:
            broadcast_shape(positions.shape, x.shape[:-1])
        except RuntimeError as err:
            raise ValueError(
                f"positions {tuple(positions.shape)} do not broadcast against x {tuple(x.shape[:-1])} (x without D)"
            ) from err
    compute_dtype = torch.promote_types(x.dtype, inv_freq.dtype)  # float32 at least
    cos, sin = rope_tables(positions, inv_freq, compute_dtype)
    return rotate_with(x.to(compute_dtype), cos, sin).to(x.dtype)


def rope(x: Tensor, positions: Tensor, base: float = 10000.0) -> Tensor:
    """Pure-function RoPE: :func:`apply_rope` with frequencies built for ``x.shape[-1]`` and ``base``."""
    return apply_rope(x, positions, rope_inverse_frequencies(x.shape[-1], base, device=x.device))


class RotaryEmbedding(nn.Module):
    """RoPE over a head dim ``head_dim`` (even); holds the frequencies as a non-persistent buffer.

    ``apply(x (..., T, head_dim), positions (T,) or broadcastable to x.shape[:-1]) -> same shape``.
    """

    inv_freq: Tensor

    def __init__(self, head_dim: int, base: float = 10000.0) -> None:
        super().__init__()
        self.head_dim = head_dim
        self.base = base
        self.register_buffer("inv_freq", rope_inverse_frequencies(head_dim, base), persistent=False)
        self._tables: dict[tuple, Tensor] = {}  # relative_rotations, per window, dtype and device

    def relative_rotations(self, window: int, dtype: torch.dtype, device: torch.device) -> Tensor:
        """``(head_dim, window * head_dim)``: ``(q @ M).reshape(..., window, head_dim)[..., s, :]`` is ``q`` rotated to
        position ``window - 1 - s``, in the compute dtype of ``dtype`` inputs (float32 at least); cached.

        Why: a query at position ``m`` and a key at ``n`` score ``rope(q, m) . rope(k, n) = rope(q, m - n) . k`` (the
        rotations are orthogonal and compose by adding angles), so a query at the window's last slot can meet the
        window's un-rotated keys rotated once per slot offset: one matmul instead of rotating the query and all keys.
        Built by rotating the identity's rows (the rotation is linear in ``x``)."""
        compute = torch.promote_types(dtype, self.inv_freq.dtype)
        key = (window, compute, self.inv_freq.dtype, device)
        cached = self._tables.get(key)
        if cached is None:
            # Built outside inference mode, so a matrix first made during `predict` still works in a training step
            # (a traced export sees it as a constant).
            with torch.inference_mode(False), torch.no_grad():
                offsets = torch.arange(window - 1, -1, -1, device=device)  # slot s -> offset window - 1 - s
                cos, sin = rope_tables(offsets, self.inv_freq.to(device), compute)  # (W, D)
                eye = torch.eye(self.head_dim, dtype=compute, device=device)[:, None, :]  # (D, 1, D)
                cached = self._tables[key] = rotate_with(eye, cos, sin).reshape(self.head_dim, -1)
        return cached

    def apply(self, x, positions: Tensor | None = None):  # type: ignore[override]
        """Rotate ``x (..., T, head_dim)`` by ``positions``; see :func:`apply_rope`.

        ``nn.Module.apply(fn)`` (recursive init, called on every child by a parent's ``apply``) keeps
        working: a single callable argument is passed on to it.
        """
        if positions is None:
            if callable(x) and not isinstance(x, Tensor):
                return super().apply(x)
            raise ValueError("RotaryEmbedding.apply(x, positions) needs positions")
        if not is_exporting() and x.shape[-1] != self.head_dim:
            raise ValueError(f"RotaryEmbedding(head_dim={self.head_dim}) got x {tuple(x.shape)}")
        return apply_rope(x, positions, self.inv_freq)

    def forward(self, x: Tensor, positions: Tensor) -> Tensor:
        """Same as :meth:`apply`."""
        return self.apply(x, positions)
