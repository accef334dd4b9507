"""Conditioned multi-view cross-attention of EPFv2 (paper Eq. 7, supplementary Tab. "(3) EPFv2 w/ 1 Query").

    q'  = Linear( Concat_v( MHA^(q + sigma_v,  F_v + Psi,  F_v) ) )          (Eq. 7)
    out = LayerNorm(q + q')                                                  (residual + post-norm)

* ``MHA^`` is multi-head attention WITHOUT its output projection; ``q_proj / k_proj / v_proj``
  (``Linear(C, C)`` with bias) are shared by all views, each view is attended independently, and the
  per-view results ``(V, C)`` (heads concatenated inside each view) are concatenated view-major into
  ``V * C`` and fused by ``out_proj = Linear(V * C, C)``. At C = 128, V = 2 the parameters are exactly
  16,512 / 16,512 / 16,512 / 32,896 / 256 = 82,688 (the supplementary's table).
* Where the residual goes (the paper does not say; this is a decision): the module owns the table's
  ``norm`` and applies it post-norm, ``norm(query + out_proj(concat))``, as in the DETR / SAM decoders
  the paper cites. The decoder layer therefore adds no extra residual around this module.
* ``sigma_v`` (the condition: camera embedding xi_v, plus the projected-2D-keypoint MLP in the
  refinement stage, Eq. 8) is computed by the caller; ``Psi`` (2D image positional encoding) is added
  to the keys only, as Eq. 7 has it. ``value_position=True`` adds it to the values too (``MHA^(q + sigma_v, F_v + Psi,
  F_v + Psi)``), a deviation from the paper for encoders whose features do not say where a token is (a frozen
  convolutional backbone is translation-equivariant): one query token per view can then read where the tokens it
  attends to lie, not only what they hold.
* ``key_padding_mask`` follows ``nn.MultiheadAttention``: True = padded, not attended. Masking is an
  additive float bias with the dtype's most negative finite value (no -inf). A view with every key
  padded is computed unmasked and its contribution then set to exactly zero (no NaN, also in fp16).
* Computed re-associated, because there is ONE query token per view: with ``k_l = W_k x_l + b_k`` and
  ``x_l = F_l + Psi_l``, head h's score is ``q_h . k_l = (W_k,h^T q_h) . x_l + q_h . b_k,h`` and its output
  ``sum_l a_l (W_v,h F_l + b_v,h) = W_v,h (sum_l a_l F_l) + b_v,h`` (the weights sum to 1). So the keys and values
  of the L image tokens are never projected: per view and head one C-vector ``W_k,h^T q_h`` meets the L tokens and
  the attention-weighted token is projected once. The same function, for L = 80 tokens per view (C = 128, 8 heads),
  about 13x fewer FLOPs than projecting every token (1.6 instead of 21 MFLOPs per layer and frame, 4 views);
  equal to the per-token form up to float rounding (checked against it in the tests). The ``q . b_k`` term does not
  change the softmax; it is kept so the computation, and ``k_proj.bias``'s gradient (exactly what autograd of the
  per-token form gives; a parameter without one would trip DDP), stay the textbook ones.
* Only ``Linear``, ``matmul``, ``softmax``, ``reshape`` and elementwise ops: exports to ONNX (opset 17).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from epfv2_zoo.geometry.shapes import broadcast_shape
from epfv2_zoo.layers.mlp import apply_layer
from epfv2_zoo.layers.rope import is_exporting

Tensor = torch.Tensor


def padding_mask_to_bias(key_padding_mask: Tensor, dtype: torch.dtype) -> Tensor:
    """``(..., L)`` bool, True = padded -> additive ``(..., L)`` bias: 0 where attended, dtype-min where padded."""
    if key_padding_mask.dtype != torch.bool:  # a dtype, not a traced shape: safe while exporting
        raise ValueError(f"key_padding_mask must be bool (True = padded), got {key_padding_mask.dtype}")
    zeros = torch.zeros(key_padding_mask.shape, dtype=dtype, device=key_padding_mask.device)
    return zeros.masked_fill(key_padding_mask, torch.finfo(dtype).min)



class MultiViewCrossAttention(nn.Module):
    """One query token per sample attends to each of ``num_views`` feature maps; see module docstring.

    Args:
        dim: channels C of the query and of the image features.
        num_heads: attention heads (C must be divisible by it).
        num_views: V, the number of camera views (fixes ``out_proj``'s input size V * C).
        dropout: attention-weight dropout (training only).
        value_position: add the keys' positional encoding to the values too (module docstring; not Eq. 7).
    """

    def __init__(self, dim: int = 128, num_heads: int = 8, num_views: int = 2, dropout: float = 0.0,
                 value_position: bool = False) -> None:
        super().__init__()
        if dim % num_heads != 0:
            raise ValueError(f"dim {dim} must be divisible by num_heads {num_heads}")
        if num_views < 1:
            raise ValueError(f"num_views must be >= 1, got {num_views}")
        self.dim = dim
        self.num_heads = num_heads
        self.num_views = num_views
        self.head_dim = dim // num_heads
        self.dropout = dropout
        self.value_position = value_position
        self.q_proj = nn.Linear(dim, dim)
        self.k_proj = nn.Linear(dim, dim)
        self.v_proj = nn.Linear(dim, dim)
        self.out_proj = nn.Linear(num_views * dim, dim)
        self.norm = nn.LayerNorm(dim)

    def _check(self, query: Tensor, condition: Tensor | None, features: Tensor, pos: Tensor | None,
               key_padding_mask: Tensor | None) -> None:
        if is_exporting():
            return
        n, c, v = query.shape[0], self.dim, self.num_views
        if query.dim() != 2 or query.shape[1] != c:
            raise ValueError(f"query must be (N, {c}), got {tuple(query.shape)}")
        if features.dim() != 4 or features.shape[0] != n or features.shape[1] != v or features.shape[3] != c:
            raise ValueError(f"features must be (N={n}, V={v}, L, C={c}), got {tuple(features.shape)}")
        if condition is not None and tuple(condition.shape) != (n, v, c):
            raise ValueError(f"condition must be (N={n}, V={v}, C={c}), got {tuple(condition.shape)}")
        if pos is not None:
            if pos.shape[-1] != c or pos.dim() < 2 or pos.dim() > 4:
                raise ValueError(f"pos must be (L, C), (V, L, C) or (N, V, L, C), got {tuple(pos.shape)}")
            try:
                if broadcast_shape(pos.shape, features.shape) != tuple(features.shape):
                    raise RuntimeError
            except RuntimeError as err:
                raise ValueError(f"pos {tuple(pos.shape)} does not broadcast to features {tuple(features.shape)}") from err
        if key_padding_mask is not None and tuple(key_padding_mask.shape) != tuple(features.shape[:3]):
            raise ValueError(f"key_padding_mask must be (N, V, L) = {tuple(features.shape[:3])}, "
                             f"got {tuple(key_padding_mask.shape)}")

    def forward(
        self,
        query: Tensor,
        condition: Tensor | None,
        features: Tensor,
        pos: Tensor | None = None,
        key_padding_mask: Tensor | None = None,
    ) -> Tensor:
        """Attend ``query (N, C)`` to ``features (N, V, L, C)``; returns the updated token ``(N, C)``.

        Args:
            query: pose query tokens, one per sample (N = batch x frames).
            condition: ``sigma_v`` per view ``(N, V, C)``, added to the query before ``q_proj``; None = no condition.
            features: flattened per-view feature maps, L = H' x W' tokens.
            pos: positional encoding Psi added to the keys (and with ``value_position`` the values); ``(L, C)``,
                ``(V, L, C)`` or ``(N, V, L, C)``.
            key_padding_mask: ``(N, V, L)`` bool, True = padded (not attended).
        """
        self._check(query, condition, features, pos, key_padding_mask)
        n, v, length, c = features.shape
        h, dh = self.num_heads, self.head_dim
        q_in = query.unsqueeze(1).expand(n, v, c) if condition is None else query.unsqueeze(1) + condition
        q = F.linear(q_in, self.q_proj.weight, self.q_proj.bias).reshape(n * v, h, dh)  # (N*V, H, Dh)
        q_heads = q.transpose(0, 1)  # (H, N*V, Dh)
        # Re-associated attention (module docstring): u = W_k,h^T q_h meets the unprojected keys F + Psi.
        u = torch.matmul(q_heads, self.k_proj.weight.reshape(h, dh, c)).transpose(0, 1)  # (N*V, H, C)
        keys = (features if pos is None else features + pos).reshape(n * v, length, c)
        q_bias = (q * self.k_proj.bias.reshape(h, dh)).sum(-1, keepdim=True)  # (N*V, H, 1): q_h . b_k,h
        scores = (torch.matmul(u, keys.transpose(1, 2)) + q_bias) * (1.0 / math.sqrt(dh))  # (N*V, H, L)
        any_valid = None
        if key_padding_mask is not None:
            any_valid = (~key_padding_mask).any(dim=-1, keepdim=True)  # (N, V, 1)
            # A fully padded view attends to everything (never an all-masked softmax row, which could
            # be NaN in fp16 where dtype-min + score rounds to -inf); its result is zeroed below.
            pad = key_padding_mask & any_valid
            scores = scores + padding_mask_to_bias(pad.reshape(n * v, 1, length), scores.dtype)
        weights = torch.softmax(scores, dim=-1)
        if self.training and self.dropout > 0:
            weights = F.dropout(weights, self.dropout)
        values = keys if self.value_position else features.reshape(n * v, length, c)
        pooled = torch.matmul(weights, values)  # (N*V, H, C): attention-weighted tokens
        w_v = self.v_proj.weight.reshape(h, dh, c).transpose(1, 2)  # (H, C, Dh)
        attn = torch.matmul(pooled.transpose(0, 1), w_v) + self.v_proj.bias.reshape(h, 1, dh)  # (H, N*V, Dh)
        per_view = attn.transpose(0, 1).reshape(n, v, c)  # heads concatenated inside each view
        if any_valid is not None:
            per_view = per_view * any_valid.to(per_view.dtype)
        fused = F.linear(per_view.reshape(n, v * c), self.out_proj.weight, self.out_proj.bias)  # views view-major
        return apply_layer(self.norm, query + fused)
