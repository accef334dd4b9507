"""One EPFv2 pose-decoding transformer layer (paper Sec. 3.2, "Pose decoding transformer").

    q1 = CrossNorm(q + Linear(Concat_v MHA^(q + sigma_v, F_v + Psi, F_v)))   conditioned multi-view cross-attention
    q2 = TempNorm(q1 + Dropout(TemporalMHA(q1)))                             causal temporal attention (optional)
    q3 = FFNNorm(q2 + FFN(q2))                                               feed-forward

Post-norm everywhere (residual, then LayerNorm), matching the cross-attention module which owns its
``norm`` (the supplementary counts it in the attention block). ``temporal=False`` drops the temporal
block entirely (no parameters): the "w/o temporal attention" ablation and the single-frame variant.
The temporal block sees only frames of one clip; frames are flattened to ``N = B * T`` for the
cross-attention, which is per frame.
"""

from __future__ import annotations

import torch
from torch import nn

from epfv2_zoo.layers.mlp import FFN, apply_layer
from epfv2_zoo.layers.multiview_cross_attention import MultiViewCrossAttention
from epfv2_zoo.layers.temporal_attention import CausalTemporalAttention, KVCache

Tensor = torch.Tensor


class PoseDecoderLayer(nn.Module):
    """Cross-attention -> (causal temporal attention) -> FFN on one pose query token per frame.

    Args:
        dim: token channels C.
        num_heads: heads of both attentions.
        num_views: V camera views.
        ffn_dim: hidden width of the FFN.
        window: temporal window (keys per query, including itself).
        temporal: build the causal temporal attention block.
        dropout: dropout of attention weights, the temporal residual branch and the FFN.
        value_position: the cross-attention adds the positional encoding to its values too (not Eq. 7; see
            :class:`~epfv2_zoo.layers.multiview_cross_attention.MultiViewCrossAttention`).
    """

    def __init__(self, dim: int, num_heads: int, num_views: int, ffn_dim: int, window: int = 16,
                 temporal: bool = True, dropout: float = 0.0, value_position: bool = False) -> None:
        super().__init__()
        self.dim = dim
        self.num_views = num_views
        self.cross_attn = MultiViewCrossAttention(dim, num_heads, num_views, dropout=dropout,
                                                  value_position=value_position)
        self.temporal = temporal
        if temporal:
            self.temporal_attn = CausalTemporalAttention(dim, num_heads, window=window, dropout=dropout)
            self.temporal_dropout = nn.Dropout(dropout)
            self.temporal_norm = nn.LayerNorm(dim)
        self.ffn = FFN(dim, ffn_dim, dropout)
        self.ffn_norm = nn.LayerNorm(dim)

    @staticmethod
    def _flatten_pos(pos: Tensor | None, b: int, t: int) -> Tensor | None:
        """``(B, T, V, L, C)`` -> ``(B*T, V, L, C)``; ``(L, C)`` / ``(V, L, C)`` pass unchanged."""
        if pos is not None and pos.dim() == 5:
            if tuple(pos.shape[:2]) != (b, t):
                raise ValueError(f"5-D pos must start with (B, T) = ({b}, {t}), got {tuple(pos.shape)}")
            return pos.reshape(b * t, *pos.shape[2:])
        return pos

    def forward(self, query: Tensor, condition: Tensor | None, features: Tensor, pos: Tensor | None = None,
                frame_valid: Tensor | None = None, key_padding_mask: Tensor | None = None) -> Tensor:
        """Decode a clip.

        Args:
            query: ``(B, T, C)`` pose query tokens.
            condition: ``(B, T, V, C)`` per-view query condition sigma (or None).
            features: ``(B, T, V, L, C)`` flattened per-view image features.
            pos: image positional encoding for the keys, ``(L, C)``, ``(V, L, C)`` or ``(B, T, V, L, C)``.
            frame_valid: ``(B, T)`` bool, True = valid frame (temporal keys).
            key_padding_mask: ``(B, T, V, L)`` bool, True = padded image token.
        Returns:
            ``(B, T, C)``.
        """
        if query.dim() != 3 or query.shape[-1] != self.dim:
            raise ValueError(f"query must be (B, T, {self.dim}), got {tuple(query.shape)}")
        b, t, c = query.shape
        if features.dim() != 5 or tuple(features.shape[:2]) != (b, t):
            raise ValueError(f"features must be (B={b}, T={t}, V, L, C), got {tuple(features.shape)}")
        if condition is not None and (condition.dim() != 4 or tuple(condition.shape[:2]) != (b, t)):
            raise ValueError(f"condition must be (B={b}, T={t}, V, C), got {tuple(condition.shape)}")
        if key_padding_mask is not None and (key_padding_mask.dim() != 4 or tuple(key_padding_mask.shape[:2]) != (b, t)):
            raise ValueError(f"key_padding_mask must be (B={b}, T={t}, V, L), got {tuple(key_padding_mask.shape)}")
        q = self.cross_attn(
            query.reshape(b * t, c),
            None if condition is None else condition.reshape(b * t, *condition.shape[2:]),
            features.reshape(b * t, *features.shape[2:]),
            self._flatten_pos(pos, b, t),
            None if key_padding_mask is None else key_padding_mask.reshape(b * t, *key_padding_mask.shape[2:]),
        ).reshape(b, t, c)
        if self.temporal:
            attn = apply_layer(self.temporal_dropout, self.temporal_attn(q, frame_valid))
            q = apply_layer(self.temporal_norm, q + attn)
        return apply_layer(self.ffn_norm, q + self.ffn(q))

    def init_cache(self, batch: int, device: torch.device | str | None = None,
                   dtype: torch.dtype = torch.float32) -> KVCache | None:
        """Empty temporal cache for ``batch`` streams; None when ``temporal=False``."""
        return self.temporal_attn.init_cache(batch, device, dtype) if self.temporal else None

    def step(self, query: Tensor, condition: Tensor | None, features: Tensor, pos: Tensor | None,
             cache: KVCache | None, frame_valid: Tensor | None = None,
             key_padding_mask: Tensor | None = None) -> tuple[Tensor, KVCache | None]:
        """Decode one frame: ``query (B, C)``, ``condition (B, V, C)``, ``features (B, V, L, C)``,
        ``pos`` ``(L, C)`` / ``(V, L, C)`` / ``(B, V, L, C)``, ``frame_valid (B,)``, ``key_padding_mask (B, V, L)``.

        Returns ``((B, C), new_cache)``, equal to the same frame of :meth:`forward`. With ``temporal=False``
        the cache is passed through unchanged (None is fine).
        """
        q = self.cross_attn(query, condition, features, pos, key_padding_mask)
        if self.temporal:
            if cache is None:
                raise ValueError("step needs a KVCache when temporal=True (use init_cache)")
            attn, cache = self.temporal_attn.step(q, cache, frame_valid)
            q = apply_layer(self.temporal_norm, q + apply_layer(self.temporal_dropout, attn))
        return apply_layer(self.ffn_norm, q + self.ffn(q)), cache
