"""Causal temporal self-attention over pose query tokens with RoPE and a fixed-size KV cache (paper Eq. 9).

Semantics: frame t attends to itself and the previous ``window - 1`` frames (``window`` keys in all;
the paper's w = 16 by default). Queries and keys are rotated with RoPE; values are not. Standard
multi-head attention with an output projection ``out_proj``; the residual and norm belong to the caller.

Positions (why streaming equals the batch forward exactly, for any sequence length):
RoPE makes a score depend only on the query-key offset. Both paths therefore use *window-relative*
positions: the keys of the window ending at frame t sit in slots ``0 .. window-1`` (slot ``window-1``
is frame t itself) and are rotated by their slot index, the query by ``window-1``. Keys are stored
UN-rotated in the cache; the score of slot s is computed as ``rope(q, window-1-s) . k_s``, which equals
``rope(q, window-1) . rope(k_s, s)``. The batch forward gathers, for every frame, the same
``window`` slots (frames before the clip start are empty, invalid slots) and runs the same per-frame
attention as ``step``, so both run identical arithmetic; angles never exceed ``(window-1) * 1 rad``,
so there is no precision loss on hour-long streams (an absolute frame counter would grow without bound).
This banded form also costs O(T * window), not O(T^2).

Masking: ``frame_valid (B, T)`` (True = valid). An invalid frame is never attended to as a key by
another frame; every frame always attends to itself, so no row is fully masked (no NaN) and an
invalid frame's own output is still defined (callers mask its loss). Masked scores are set to the
dtype's most negative finite value (never -inf).

Cost: a streaming step attends one query to ``window`` keys, so its time is the number of ops, not FLOPs. The query
is rotated to every slot offset by one matmul with a cached matrix (:meth:`RotaryEmbedding.relative_rotations`),
the projections go through ``torch.nn.functional`` (no module-call overhead) and the attention is written out
(``softmax(masked(q k^T / sqrt(Dh))) v``, a handful of ops) instead of ``scaled_dot_product_attention``, whose CPU
kernel costs several times that for one query row. Both paths run :meth:`CausalTemporalAttention._attend_windows`,
so they stay equal.

Cache (explicit tensors, so a streaming step exports to ONNX with the cache as inputs/outputs):
``KVCache(keys (B, H, window-1, Dh), values (B, H, window-1, Dh), valid (B, window-1) bool)``,
slots ordered oldest -> newest; a rolling buffer of fixed size (no growing lists, no data-dependent shapes).
"""

from __future__ import annotations

from typing import NamedTuple

import math

import torch
import torch.nn.functional as F
from torch import nn

from epfv2_zoo.layers.rope import RotaryEmbedding, is_exporting

Tensor = torch.Tensor


class KVCache(NamedTuple):
    """Rolling temporal cache of one attention layer; slot ``window-2`` is the previous frame.

    keys, values: ``(B, H, window-1, Dh)``, keys un-rotated. valid: ``(B, window-1)`` bool.
    """

    keys: Tensor
    values: Tensor
    valid: Tensor


class CausalTemporalAttention(nn.Module):
    """Banded causal multi-head self-attention over time with RoPE; see module docstring.

    Args:
        dim: channels C of the tokens.
        num_heads: heads H (C divisible by H; C / H even for RoPE).
        window: number of keys per query including itself (>= 1).
        dropout: attention-weight dropout (training only).
        rope_base: RoPE base.
    """

    def __init__(self, dim: int, num_heads: int, window: int = 16, dropout: float = 0.0,
                 rope_base: float = 10000.0) -> None:
        super().__init__()
        if dim % num_heads != 0:
            raise ValueError(f"dim {dim} must be divisible by num_heads {num_heads}")
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.dim = dim
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.window = window
        self.dropout = dropout
        self.q_proj = nn.Linear(dim, dim)
        self.k_proj = nn.Linear(dim, dim)
        self.v_proj = nn.Linear(dim, dim)
        self.out_proj = nn.Linear(dim, dim)
        self.rope = RotaryEmbedding(self.head_dim, base=rope_base)

    # -- shared pieces --------------------------------------------------------------------------
    def _heads(self, x: Tensor) -> Tensor:
        """``(..., C) -> (..., H, Dh)``."""
        return x.reshape(*x.shape[:-1], self.num_heads, self.head_dim)

    def _attend_windows(self, q: Tensor, k_win: Tensor, v_win: Tensor, key_valid: Tensor) -> Tensor:
        """Per-frame attention over its window; the one computation both ``forward`` and ``step`` run.

        q ``(N, H, Dh)``, k_win / v_win ``(N, H, W, Dh)`` (slot W-1 = the frame itself, keys un-rotated),
        key_valid ``(N, W)`` bool. Returns ``(N, H, Dh)`` before ``out_proj``.
        """
        w = self.window
        rel = self.rope.relative_rotations(w, q.dtype, q.device)  # (Dh, W * Dh)
        dtype = rel.dtype  # float32 at least: bf16 inputs are rotated in float32 (under autocast, the matmul in bf16)
        # rope(q, w-1) . rope(k_s, s) = rope(q, w-1-s) . k_s: the query rotated once per slot offset meets the
        # un-rotated keys (RotaryEmbedding.relative_rotations), so neither the query nor the W keys are rotated.
        q_rel = torch.matmul(q if q.dtype == dtype else q.to(dtype), rel).reshape(*k_win.shape)  # (N, H, W, Dh)
        dots = (q_rel * (k_win if k_win.dtype == dtype else k_win.to(dtype))).sum(-1)
        attend = key_valid | self._self_slot(w, key_valid.device)  # a frame always attends to itself
        scores = (dots if dots.dtype == q.dtype else dots.to(q.dtype)) * (1.0 / math.sqrt(self.head_dim))
        # Masked keys get the dtype's most negative finite value (weight exactly 0, never a NaN row).
        scores = scores.masked_fill(~attend[:, None, :], torch.finfo(scores.dtype).min)  # (N, H, W)
        weights = torch.softmax(scores, dim=-1)
        if self.training and self.dropout > 0:
            weights = F.dropout(weights, self.dropout)
        return torch.matmul(weights.unsqueeze(-2), v_win).squeeze(-2)

    def _self_slot(self, w: int, device) -> Tensor:
        """``(W,)`` bool, True at the last slot (the frame itself); cached per device."""
        cache = self.__dict__.setdefault("_self_slots", {})
        hit = cache.get(device)
        if hit is None:
            with torch.inference_mode(False):
                hit = cache[device] = torch.arange(w, device=device) == w - 1
        return hit

    # -- batch (training) path ------------------------------------------------------------------
    def forward(self, x: Tensor, frame_valid: Tensor | None = None) -> Tensor:
        """``x (B, T, C)`` -> ``(B, T, C)``; ``frame_valid (B, T)`` bool, True = valid (None: all valid)."""
        if x.dim() != 3 or x.shape[-1] != self.dim:
            raise ValueError(f"x must be (B, T, {self.dim}), got {tuple(x.shape)}")
        b, t, _ = x.shape
        if frame_valid is None:
            frame_valid = torch.ones(b, t, dtype=torch.bool, device=x.device)
        elif tuple(frame_valid.shape) != (b, t) or frame_valid.dtype != torch.bool:
            raise ValueError(f"frame_valid must be bool (B, T) = ({b}, {t}), got {frame_valid.dtype} "
                             f"{tuple(frame_valid.shape)}")
        w, h, dh = self.window, self.num_heads, self.head_dim
        q = self._heads(F.linear(x, self.q_proj.weight, self.q_proj.bias))  # (B, T, H, Dh)
        k = self._heads(F.linear(x, self.k_proj.weight, self.k_proj.bias))
        v = self._heads(F.linear(x, self.v_proj.weight, self.v_proj.bias))
        # Prepend window-1 empty (invalid) frames, then gather each frame's window of slots.
        k = F.pad(k, (0, 0, 0, 0, w - 1, 0))
        v = F.pad(v, (0, 0, 0, 0, w - 1, 0))
        valid = F.pad(frame_valid, (w - 1, 0), value=False)
        index = torch.arange(t, device=x.device)[:, None] + torch.arange(w, device=x.device)[None, :]  # (T, W)
        k_win = k[:, index].permute(0, 1, 3, 2, 4).reshape(b * t, h, w, dh)  # (B*T, H, W, Dh)
        v_win = v[:, index].permute(0, 1, 3, 2, 4).reshape(b * t, h, w, dh)
        valid_win = valid[:, index].reshape(b * t, w)
        out = self._attend_windows(q.reshape(b * t, h, dh), k_win, v_win, valid_win)
        return F.linear(out.reshape(b, t, self.dim), self.out_proj.weight, self.out_proj.bias)

    # -- streaming path -------------------------------------------------------------------------
    def init_cache(self, batch: int, device: torch.device | str | None = None,
                   dtype: torch.dtype = torch.float32) -> KVCache:
        """An empty cache (all slots invalid) for ``batch`` streams."""
        shape = (batch, self.num_heads, self.window - 1, self.head_dim)
        return KVCache(
            keys=torch.zeros(shape, device=device, dtype=dtype),
            values=torch.zeros(shape, device=device, dtype=dtype),
            valid=torch.zeros(batch, self.window - 1, device=device, dtype=torch.bool),
        )

    def _check_step(self, x: Tensor, cache: KVCache, frame_valid: Tensor | None) -> None:
        if x.dim() != 2 or x.shape[-1] != self.dim:
            raise ValueError(f"x must be (B, {self.dim}), got {tuple(x.shape)}")
        b = x.shape[0]
        expected = (b, self.num_heads, self.window - 1, self.head_dim)
        if tuple(cache.keys.shape) != expected or tuple(cache.values.shape) != expected:
            raise ValueError(f"cache keys/values must be {expected}, got {tuple(cache.keys.shape)}, "
                             f"{tuple(cache.values.shape)}")
        if tuple(cache.valid.shape) != (b, self.window - 1) or cache.valid.dtype != torch.bool:
            raise ValueError(f"cache.valid must be bool ({b}, {self.window - 1}), got {tuple(cache.valid.shape)}")
        if frame_valid is not None and (tuple(frame_valid.shape) != (b,) or frame_valid.dtype != torch.bool):
            raise ValueError(f"frame_valid must be bool ({b},), got {frame_valid.dtype} {tuple(frame_valid.shape)}")

    def step(self, x: Tensor, cache: KVCache, frame_valid: Tensor | None = None) -> tuple[Tensor, KVCache]:
        """One frame ``x (B, C)`` -> ``(y (B, C), new_cache)``; equals row t of :meth:`forward`.

        ``frame_valid (B,)`` bool marks whether this frame may be attended by later frames (None: valid).
        """
        if not is_exporting():
            self._check_step(x, cache, frame_valid)
        b = x.shape[0]
        if frame_valid is None:
            frame_valid = torch.ones_like(x[:, :1], dtype=torch.bool)  # (B, 1), batch size traced from x
        else:
            frame_valid = frame_valid[:, None]
        q = self._heads(F.linear(x, self.q_proj.weight, self.q_proj.bias))  # (B, H, Dh)
        k_new = self._heads(F.linear(x, self.k_proj.weight, self.k_proj.bias)).unsqueeze(2)  # (B, H, 1, Dh)
        v_new = self._heads(F.linear(x, self.v_proj.weight, self.v_proj.bias)).unsqueeze(2)
        k_win = torch.cat((cache.keys, k_new), dim=2)  # (B, H, W, Dh)
        v_win = torch.cat((cache.values, v_new), dim=2)
        valid_win = torch.cat((cache.valid, frame_valid), dim=1)  # (B, W)
        out = self._attend_windows(q, k_win, v_win, valid_win)
        y = F.linear(out.reshape(b, self.dim), self.out_proj.weight, self.out_proj.bias)
        return y, KVCache(k_win[:, :, 1:], v_win[:, :, 1:], valid_win[:, 1:])
