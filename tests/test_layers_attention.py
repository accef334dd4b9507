"""Tests of the reusable blocks: MLP/FFN, RoPE, multi-view cross-attention, causal temporal attention, decoder layer."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from epfv2_zoo.layers.decoder_layer import PoseDecoderLayer
from epfv2_zoo.layers.mlp import FFN, MLP
from epfv2_zoo.layers.multiview_cross_attention import MultiViewCrossAttention
from epfv2_zoo.layers.rope import RotaryEmbedding, rope, rope_inverse_frequencies
from epfv2_zoo.layers.temporal_attention import CausalTemporalAttention, KVCache


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# ---------------------------------------------------------------- MLP


def test_mlp_layers_and_shapes():
    mlp = MLP(7, 16, 5, num_layers=3, dropout=0.1)
    linears = [m for m in mlp.modules() if isinstance(m, nn.Linear)]
    assert [(l.in_features, l.out_features) for l in linears] == [(7, 16), (16, 16), (16, 5)]
    assert mlp(torch.randn(2, 3, 7)).shape == (2, 3, 5)
    assert isinstance(list(mlp.layers)[-1], nn.Linear)  # no activation after the last layer
    single = MLP(4, 99, 2, num_layers=1)
    assert n_params(single) == 4 * 2 + 2
    ffn = FFN(8, 32)
    assert ffn(torch.randn(5, 8)).shape == (5, 8)
    assert n_params(ffn) == 8 * 32 + 32 + 32 * 8 + 8
    with pytest.raises(ValueError):
        mlp(torch.randn(2, 6))
    with pytest.raises(ValueError):
        MLP(4, 4, 4, num_layers=0)


# ---------------------------------------------------------------- RoPE


def test_rope_matches_complex_rotation_reference():
    # Reference: Su et al.'s rotation as complex multiplication of the pairs (x_i, x_{i + D/2}).
    d, t = 8, 5
    x = torch.randn(3, t, d, dtype=torch.float64)
    pos = torch.tensor([0.0, 1.0, 2.5, 7.0, 100.0], dtype=torch.float64)
    inv = 10000.0 ** (-torch.arange(0, d, 2, dtype=torch.float64) / d)
    z = torch.complex(x[..., : d // 2], x[..., d // 2 :]) * torch.exp(1j * pos[:, None] * inv)
    ref = torch.cat((z.real, z.imag), dim=-1)
    torch.testing.assert_close(rope(x, pos), ref, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(rope(x, torch.zeros(t)), x)  # position 0 is the identity
    torch.testing.assert_close(rope(x, pos).norm(dim=-1), x.norm(dim=-1))  # a rotation


def test_rope_scores_depend_only_on_relative_position():
    emb = RotaryEmbedding(16)
    q, k = torch.randn(2, 1, 16), torch.randn(2, 1, 16)

    def score(m: float, n: float) -> torch.Tensor:
        return (emb.apply(q, torch.tensor([m])) * emb.apply(k, torch.tensor([n]))).sum(-1)

    torch.testing.assert_close(score(3, 1), score(10, 8), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(score(0, 5), score(20, 25), rtol=1e-5, atol=1e-5)
    assert not torch.allclose(score(3, 1), score(3, 2))


def test_rope_relative_rotations_rotate_to_each_slot_offset():
    emb = RotaryEmbedding(16)
    q = torch.randn(3, 2, 16)
    rel = emb.relative_rotations(5, q.dtype, q.device)  # (16, 5 * 16)
    got = (q @ rel).reshape(3, 2, 5, 16)
    for s in range(5):
        torch.testing.assert_close(got[:, :, s], emb.apply(q, torch.tensor(4 - s)), atol=1e-6, rtol=0)
    assert emb.relative_rotations(5, q.dtype, q.device) is rel  # cached
    # The score it gives equals rotating both: rope(q, 4) . rope(k, s).
    k = torch.randn(3, 2, 5, 16)
    both = (emb.apply(q, torch.tensor(4))[:, :, None] * emb.apply(k, torch.arange(5.0))).sum(-1)
    torch.testing.assert_close((got * k).sum(-1), both, atol=1e-5, rtol=0)


def test_rope_positions_broadcast_long_and_batched():
    emb = RotaryEmbedding(4)
    x = torch.randn(2, 3, 5, 4)  # (B, H, T, D)
    per_batch = torch.stack((torch.arange(5), torch.arange(5) + 2))  # (B, T) long
    out = emb.apply(x, per_batch[:, None, :])
    torch.testing.assert_close(out[1], emb.apply(x[1], torch.arange(5) + 2))
    torch.testing.assert_close(emb(x, torch.arange(5)), emb.apply(x, torch.arange(5.0)))
    with pytest.raises(ValueError):
        emb.apply(x, torch.arange(4))
    with pytest.raises(ValueError):
        rope_inverse_frequencies(5)


def test_rope_module_keeps_nn_module_apply():
    parent = nn.Sequential(nn.Linear(2, 2), RotaryEmbedding(4))
    visited = []
    parent.apply(lambda m: visited.append(type(m).__name__))
    assert "RotaryEmbedding" in visited and "Linear" in visited
    assert "inv_freq" not in parent.state_dict().keys().__str__()  # non-persistent buffer


# ---------------------------------------------------------------- multi-view cross-attention


def test_cross_attention_parameter_table_exact():
    # Supplementary table "(3) EPFv2 w/ 1 Query Standard Attention", C = 128, V = 2.
    attn = MultiViewCrossAttention(dim=128, num_heads=8, num_views=2)
    counts = {name: n_params(m) for name, m in attn.named_children()}
    assert counts == {"q_proj": 16512, "k_proj": 16512, "v_proj": 16512, "out_proj": 32896, "norm": 256}
    assert n_params(attn) == 82688
    assert n_params(MultiViewCrossAttention(dim=128, num_heads=4, num_views=2)) == 82688


def _reference_cross_attention(m: MultiViewCrossAttention, query, condition, features, pos, pad=None,
                               value_position=False):
    """Eq. 7 written out per view and per head with an explicit softmax (``value_position``: Psi on the values too)."""
    n, v, length, c = features.shape
    h, dh = m.num_heads, m.head_dim
    outs = []
    for vi in range(v):
        q = m.q_proj(query + condition[:, vi]).reshape(n, h, dh)
        k = m.k_proj(features[:, vi] + pos).reshape(n, length, h, dh)
        val = m.v_proj(features[:, vi] + (pos if value_position else 0)).reshape(n, length, h, dh)
        logits = torch.einsum("nhd,nlhd->nhl", q, k) / math.sqrt(dh)
        if pad is not None:
            logits = logits.masked_fill(pad[:, vi, None, :], float("-inf"))
        w = logits.softmax(-1)
        outs.append(torch.einsum("nhl,nlhd->nhd", w, val).reshape(n, c))
    return m.norm(query + m.out_proj(torch.cat(outs, dim=-1)))


def test_cross_attention_matches_eq7_reference_and_masks():
    m = MultiViewCrossAttention(dim=16, num_heads=4, num_views=3).eval()
    n, v, length, c = 4, 3, 6, 16
    query, cond = torch.randn(n, c), torch.randn(n, v, c)
    feats, pos = torch.randn(n, v, length, c), torch.randn(length, c)
    out = m(query, cond, feats, pos)
    assert out.shape == (n, c)
    torch.testing.assert_close(out, _reference_cross_attention(m, query, cond, feats, pos), rtol=1e-5, atol=1e-5)
    # Padding: masked tokens' content is irrelevant; result equals the reference with -inf masking.
    pad = torch.zeros(n, v, length, dtype=torch.bool)
    pad[:, :, 4:] = True
    pad[0, 1, :] = False
    out_pad = m(query, cond, feats, pos, key_padding_mask=pad)
    torch.testing.assert_close(out_pad, _reference_cross_attention(m, query, cond, feats, pos, pad), rtol=1e-5, atol=1e-5)
    feats2 = feats.clone()
    feats2[pad] = 1e3 * torch.randn(int(pad.sum()), c)
    torch.testing.assert_close(m(query, cond, feats2, pos, key_padding_mask=pad), out_pad)
    # A fully padded view gives no NaN and contributes exactly nothing.
    pad_all = torch.zeros(n, v, length, dtype=torch.bool)
    pad_all[:, 2] = True
    out_all = m(query, cond, feats, pos, key_padding_mask=pad_all)
    assert torch.isfinite(out_all).all()
    ref = m.norm(query + m.out_proj(torch.cat((
        _per_view(m, query, cond, feats, pos, 0), _per_view(m, query, cond, feats, pos, 1), torch.zeros(n, c)), -1)))
    torch.testing.assert_close(out_all, ref, rtol=1e-5, atol=1e-5)


def test_cross_attention_value_position_matches_reference():
    # The deviation switch: the values read F + Psi, so the output moves with where the attended tokens lie.
    m = MultiViewCrossAttention(dim=16, num_heads=4, num_views=3, value_position=True).eval()
    query, cond = torch.randn(4, 16), torch.randn(4, 3, 16)
    feats, pos = torch.randn(4, 3, 6, 16), torch.randn(6, 16)
    out = m(query, cond, feats, pos)
    torch.testing.assert_close(out, _reference_cross_attention(m, query, cond, feats, pos, value_position=True),
                               rtol=1e-5, atol=1e-5)
    paper = MultiViewCrossAttention(dim=16, num_heads=4, num_views=3).eval()
    paper.load_state_dict(m.state_dict())  # the switch adds no parameter
    assert not torch.allclose(paper(query, cond, feats, pos), out)
    # with one token a view the paper's output ignores Psi; with the switch it does not
    one = feats[:, :, :1]
    torch.testing.assert_close(paper(query, cond, one, pos[:1]), paper(query, cond, one, 2 * pos[:1]))
    assert not torch.allclose(m(query, cond, one, pos[:1]), m(query, cond, one, 2 * pos[:1]))


def _per_view(m, query, cond, feats, pos, vi):
    one = MultiViewCrossAttention(m.dim, m.num_heads, 1)
    for name in ("q_proj", "k_proj", "v_proj"):
        getattr(one, name).load_state_dict(getattr(m, name).state_dict())
    n, c = query.shape
    q = one.q_proj(query + cond[:, vi]).reshape(n, m.num_heads, 1, m.head_dim)
    k = one.k_proj(feats[:, vi] + pos).reshape(n, -1, m.num_heads, m.head_dim).transpose(1, 2)
    val = one.v_proj(feats[:, vi]).reshape(n, -1, m.num_heads, m.head_dim).transpose(1, 2)
    return torch.nn.functional.scaled_dot_product_attention(q, k, val).reshape(n, c)


def test_cross_attention_pos_only_on_keys_and_condition_optional():
    m = MultiViewCrossAttention(dim=8, num_heads=2, num_views=2).eval()
    query, cond, feats = torch.randn(3, 8), torch.randn(3, 2, 8), torch.randn(3, 2, 1, 8)
    # With a single key the softmax weight is 1: a key-only positional term cannot change the output.
    torch.testing.assert_close(m(query, cond, feats, torch.randn(1, 8)), m(query, cond, feats, None))
    feats5 = torch.randn(3, 2, 5, 8)
    assert not torch.allclose(m(query, cond, feats5, torch.randn(5, 8)), m(query, cond, feats5, None))
    per_sample_pos = torch.randn(3, 2, 5, 8)
    assert m(query, None, feats5, per_sample_pos).shape == (3, 8)
    torch.testing.assert_close(m(query, None, feats5), m(query, torch.zeros(3, 2, 8), feats5))
    with pytest.raises(ValueError):
        m(query, cond, torch.randn(3, 3, 5, 8))  # wrong V
    with pytest.raises(ValueError):
        m(query, cond, feats5, torch.randn(4, 8))  # wrong L


# ---------------------------------------------------------------- causal temporal attention


def _dense_reference(m: CausalTemporalAttention, x: torch.Tensor, frame_valid: torch.Tensor) -> torch.Tensor:
    """Full (T x T) attention with ABSOLUTE RoPE positions and an explicit banded causal mask."""
    b, t, c = x.shape
    h, dh, w = m.num_heads, m.head_dim, m.window
    q = m.q_proj(x).reshape(b, t, h, dh).transpose(1, 2)
    k = m.k_proj(x).reshape(b, t, h, dh).transpose(1, 2)
    v = m.v_proj(x).reshape(b, t, h, dh).transpose(1, 2)
    pos = torch.arange(t, dtype=torch.float64)
    q, k = rope(q.double(), pos), rope(k.double(), pos)
    logits = q @ k.transpose(-1, -2) / math.sqrt(dh)
    ti, si = torch.arange(t)[:, None], torch.arange(t)[None, :]
    allowed = (si <= ti) & (si > ti - w) & (frame_valid[:, None, None, :] | (si == ti))
    logits = logits.masked_fill(~allowed, float("-inf"))
    out = (logits.softmax(-1) @ v.double()).float()
    return m.out_proj(out.transpose(1, 2).reshape(b, t, c))


def _stream(m: CausalTemporalAttention, x: torch.Tensor, frame_valid: torch.Tensor | None = None) -> torch.Tensor:
    cache = m.init_cache(x.shape[0])
    ys = []
    for t in range(x.shape[1]):
        y, cache = m.step(x[:, t], cache, None if frame_valid is None else frame_valid[:, t])
        assert cache.keys.shape == (x.shape[0], m.num_heads, m.window - 1, m.head_dim)  # fixed size
        ys.append(y)
    return torch.stack(ys, dim=1)


def test_temporal_batch_equals_dense_reference_and_streaming():
    m = CausalTemporalAttention(dim=16, num_heads=2, window=16).eval()
    x = torch.randn(2, 40, 16)
    valid = torch.rand(2, 40) > 0.25
    out = m(x, valid)
    assert out.shape == (2, 40, 16)
    torch.testing.assert_close(out, _dense_reference(m, x, valid), rtol=1e-5, atol=1e-5)
    streamed = _stream(m, x, valid)
    assert (streamed - out).abs().max().item() <= 1e-5
    torch.testing.assert_close(_stream(m, x), m(x), rtol=1e-5, atol=1e-5)


def test_temporal_band_is_causal_and_windowed():
    w, t = 4, 12
    m = CausalTemporalAttention(dim=8, num_heads=2, window=w).eval()
    x = torch.randn(1, t, 8)
    base = m(x)
    s = 5
    x2 = x.clone()
    x2[:, s] += 1.0
    changed = (m(x2) - base).abs().amax(-1)[0] > 1e-6
    assert changed.tolist() == [s <= i < s + w for i in range(t)]


def test_temporal_window_one_is_per_frame():
    m = CausalTemporalAttention(dim=8, num_heads=2, window=1).eval()
    x = torch.randn(2, 7, 8)
    out = m(x)
    torch.testing.assert_close(out, m.out_proj(m.v_proj(x)), rtol=1e-5, atol=1e-5)  # only itself: y = W_o v
    for i in range(7):
        torch.testing.assert_close(out[:, i : i + 1], m(x[:, i : i + 1]))
    torch.testing.assert_close(_stream(m, x), out, rtol=1e-6, atol=1e-6)


def test_temporal_invalid_frames_are_not_keys():
    m = CausalTemporalAttention(dim=8, num_heads=2, window=6).eval()
    x = torch.randn(1, 10, 8)
    valid = torch.ones(1, 10, dtype=torch.bool)
    valid[0, [3, 4]] = False
    out = m(x, valid)
    x2 = x.clone()
    x2[0, [3, 4]] = 100.0 * torch.randn(2, 8)
    out2 = m(x2, valid)
    others = [i for i in range(10) if i not in (3, 4)]
    torch.testing.assert_close(out2[0, others], out[0, others])
    assert torch.isfinite(m(x, torch.zeros(1, 10, dtype=torch.bool))).all()  # all invalid: self only, no NaN
    torch.testing.assert_close(m(x, torch.zeros(1, 10, dtype=torch.bool)), m.out_proj(m.v_proj(x)), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(_stream(m, x2, valid), out2, rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError):
        m(x, torch.ones(1, 9, dtype=torch.bool))
    with pytest.raises(ValueError):
        m.step(x[:, 0], m.init_cache(2))


# ---------------------------------------------------------------- decoder layer


def _decoder_inputs(b=2, t=20, v=2, length=6, c=16):
    return (torch.randn(b, t, c), torch.randn(b, t, v, c), torch.randn(b, t, v, length, c), torch.randn(length, c))


def test_decoder_layer_stream_equals_forward():
    layer = PoseDecoderLayer(dim=16, num_heads=2, num_views=2, ffn_dim=32, window=8).eval()
    query, cond, feats, pos = _decoder_inputs()
    valid = torch.rand(2, 20) > 0.2
    out = layer(query, cond, feats, pos, frame_valid=valid)
    assert out.shape == (2, 20, 16)
    cache = layer.init_cache(2)
    ys = []
    for t in range(20):
        y, cache = layer.step(query[:, t], cond[:, t], feats[:, t], pos, cache, frame_valid=valid[:, t])
        ys.append(y)
    torch.testing.assert_close(torch.stack(ys, 1), out, rtol=1e-5, atol=1e-5)
    # Per-sample positional encodings (B, T, V, L, C) are accepted too.
    pos5 = pos.expand(2, 20, 2, 6, 16)
    torch.testing.assert_close(layer(query, cond, feats, pos5, frame_valid=valid), out)


def test_decoder_layer_without_temporal_is_per_frame():
    layer = PoseDecoderLayer(dim=16, num_heads=2, num_views=2, ffn_dim=32, temporal=False).eval()
    with_t = PoseDecoderLayer(dim=16, num_heads=2, num_views=2, ffn_dim=32, temporal=True)
    assert n_params(with_t) - n_params(layer) == 4 * (16 * 16 + 16) + 2 * 16
    query, cond, feats, pos = _decoder_inputs(t=5)
    out = layer(query, cond, feats, pos)
    for t in range(5):
        y, cache = layer.step(query[:, t], cond[:, t], feats[:, t], pos, None)
        assert cache is None
        torch.testing.assert_close(y, out[:, t], rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------- ONNX


def _ort_session(model: nn.Module, args: tuple, path, input_names, output_names, dynamic_axes=None):
    ort = pytest.importorskip("onnxruntime")
    torch.onnx.export(model, args, str(path), opset_version=17, dynamo=False, input_names=input_names,
                      output_names=output_names, dynamic_axes=dynamic_axes)
    return ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_cross_attention_exports_to_onnx(tmp_path):
    m = MultiViewCrossAttention(dim=16, num_heads=4, num_views=2).eval()
    query, cond, feats, pos = torch.randn(3, 16), torch.randn(3, 2, 16), torch.randn(3, 2, 6, 16), torch.randn(6, 16)
    pad = torch.zeros(3, 2, 6, dtype=torch.bool)
    pad[1, 0, 3:] = True
    sess = _ort_session(m, (query, cond, feats, pos, pad), tmp_path / "mvca.onnx",
                        ["query", "condition", "features", "pos", "key_padding_mask"], ["out"],
                        dynamic_axes={"query": {0: "n"}, "condition": {0: "n"}, "features": {0: "n"},
                                      "key_padding_mask": {0: "n"}, "out": {0: "n"}})
    for n in (3, 5):  # a batch size other than the traced one
        q, c, f = torch.randn(n, 16), torch.randn(n, 2, 16), torch.randn(n, 2, 6, 16)
        kp = torch.rand(n, 2, 6) > 0.7
        (onnx_out,) = sess.run(None, {"query": q.numpy(), "condition": c.numpy(), "features": f.numpy(),
                                      "pos": pos.numpy(), "key_padding_mask": kp.numpy()})
        np.testing.assert_allclose(onnx_out, m(q, c, f, pos, kp).detach().numpy(), rtol=1e-4, atol=1e-4)


class _TemporalStep(nn.Module):
    """Flat-tensor export wrapper: (x, keys, values, valid) -> (y, keys, values, valid)."""

    def __init__(self, attn: CausalTemporalAttention) -> None:
        super().__init__()
        self.attn = attn

    def forward(self, x, keys, values, valid):
        y, cache = self.attn.step(x, KVCache(keys, values, valid))
        return y, cache.keys, cache.values, cache.valid


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_temporal_step_with_explicit_cache_exports_to_onnx(tmp_path):
    attn = CausalTemporalAttention(dim=16, num_heads=2, window=4).eval()
    cache = attn.init_cache(2)
    sess = _ort_session(_TemporalStep(attn), (torch.randn(2, 16), *cache), tmp_path / "temporal_step.onnx",
                        ["x", "keys", "values", "valid"], ["y", "new_keys", "new_values", "new_valid"])
    x = torch.randn(2, 9, 16)  # longer than the window: the rolling buffer wraps
    feeds = {k: t.numpy() for k, t in zip(("keys", "values", "valid"), cache)}
    reference = attn(x).detach().numpy()
    for t in range(9):
        y, keys, values, valid = sess.run(None, {"x": x[:, t].numpy(), **feeds})
        np.testing.assert_allclose(y, reference[:, t], rtol=1e-4, atol=1e-4)
        feeds = {"keys": keys, "values": values, "valid": valid}
