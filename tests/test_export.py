"""ONNX export: clip and stream graphs (and the stream step split into encoder and decoder) agree with the eager
model under onnxruntime, dynamic batch, mixed-model rigs, the export-friendly replacements, `epfv2 export` and
`epfv2 bench latency --quick`."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch

from epfv2_zoo import create_model
from epfv2_zoo.cli import main
from epfv2_zoo.export import check_export, export_onnx, ort_session
from epfv2_zoo.export.inputs import default_export_rig
from epfv2_zoo.export.onnx_export import example_inputs
from epfv2_zoo.export.split import make_wrapper
from epfv2_zoo.export.wrappers import project_to_views_static
from epfv2_zoo.geometry.rig import EXAMPLE_RIG_PATH, Rig, project_to_views


@pytest.fixture(autouse=True)
def _one_thread():
    """The CI machine is shared: one intra-op thread is faster and steadier than several contended ones."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def tiny():
    """epfv2-tiny with random weights; the zero-initialised last layer of the refinement head gets weights too,
    so every output depends on the inputs (else joints would be the constant rest pose and agree trivially)."""
    torch.manual_seed(0)
    model = create_model("epfv2-tiny").eval()
    with torch.no_grad():
        model.refine_head.mlp.layers[-1].weight.normal_(0, 0.05)
    return model


def mixed_rig() -> Rig:
    """The shipped example rig (pinhole + Kannala-Brandt) at the tiny model's 80 x 64 px."""
    return Rig.load(EXAMPLE_RIG_PATH).resized(80, 64)


def test_clip_export_matches_eager_with_dynamic_batch(tiny, tmp_path):
    exported = export_onnx(tiny, tmp_path / "clip.onnx", "clip")
    assert exported.frames == tiny.cfg.decoder.window
    assert exported.output_names == ["joints_headset", "joints_world", "proposal", "cholesky"]
    report = check_export(tiny, exported, batch_size=2)  # exported with B = 1
    assert report.passed, report.summary()
    assert set(report.cases) == {"random", "synthetic"}
    assert report.worst <= 1e-4 and report.batch_size == 2
    # Batch 3 straight through onnxruntime: shapes follow the batch, values differ per sample.
    wrapper = make_wrapper(tiny, exported.rig, "clip")
    flat = example_inputs(wrapper, exported.rig, 3, exported.frames, 64, 80, seed=5)
    out = ort_session(exported.path).run(None, {n: x.numpy() for n, x in zip(exported.input_names, flat)})
    assert out[0].shape == (3, exported.frames, 26, 3) and out[3].shape == (3, exported.frames, 26, 3, 3)
    assert np.abs(out[0][0] - out[0][1]).max() > 1e-3
    meta = {p.key: p.value for p in onnx.load(str(exported.path)).metadata_props}
    # exported without a rig: the model's own (the preset's Double Sphere side cameras)
    assert meta["epfv2.mode"] == "clip" and json.loads(meta["epfv2.view_models"]) == ["double_sphere"] * 2


def test_stream_export_feeds_state_back_past_the_window(tiny, tmp_path):
    exported = export_onnx(tiny, tmp_path / "stream.onnx", "stream")
    window = tiny.cfg.decoder.window
    assert exported.state_pairs["next_cache_keys_0"] == "cache_keys_0"
    assert all(exported.state_pairs[o] in exported.input_names for o in exported.state_pairs)
    report = check_export(tiny, exported, batch_size=2, frames=window + 3)
    assert report.frames > window
    assert report.passed, report.summary()
    assert "next_cache_values_1" in report.max_abs_diff


def test_mixed_model_rig_exports(tiny, tmp_path):
    rig = mixed_rig()
    exported = export_onnx(tiny, tmp_path / "mixed.onnx", "clip", frames=2, rig=rig)
    assert exported.view_models == ("pinhole", "kannala_brandt")
    report = check_export(tiny, exported, batch_size=2)
    assert report.passed, report.summary()


def test_export_friendly_pieces_equal_the_library():
    rig = mixed_rig().to_batch(2)
    points = torch.randn(2, 3, 26, 3) * 0.3 + torch.tensor([0.0, -0.8, 0.4])
    pixels, valid = project_to_views(rig, points)
    static_pixels, static_valid = project_to_views_static(("pinhole", "kannala_brandt"), rig, points)
    assert valid.any() and (~valid).any()
    torch.testing.assert_close(static_pixels, pixels, rtol=0, atol=0)
    assert torch.equal(static_valid, valid)


def test_export_rejects_what_it_cannot_serve(tiny, tmp_path):
    with pytest.raises(ValueError, match="mode must be one of"):
        export_onnx(tiny, tmp_path / "x.onnx", "video")
    with pytest.raises(ValueError, match=r"takes 2 views of \(H, W\) = \(64, 80\)"):
        export_onnx(tiny, tmp_path / "x.onnx", height=128)
    with pytest.raises(ValueError, match="stream mode exports one frame"):
        export_onnx(tiny, tmp_path / "x.onnx", "stream", frames=4)
    rig = default_export_rig(2, 64, 80)
    batch = rig.to_batch(2)
    batch.model_ids[1, 0] = 1
    batch.model_names = ("pinhole", "kannala_brandt")
    with pytest.raises(ValueError, match="one rig layout"):
        make_wrapper(tiny, batch, "clip")


def test_split_export_is_the_stream_step_cut_at_the_features(tiny, tmp_path):
    encoder = export_onnx(tiny, tmp_path / "encoder.onnx", "encoder")
    decoder = export_onnx(tiny, tmp_path / "decoder.onnx", "decoder")
    assert encoder.input_names == ["images"] and encoder.output_names == ["features"]
    assert decoder.input_names[:2] == ["features", "world_from_headset"] and "images" not in decoder.input_names
    assert decoder.state_pairs == export_onnx(tiny, tmp_path / "stream.onnx", "stream").state_pairs
    feats, _ = tiny.encode(torch.zeros(1, 1, 2, 1, 64, 80))
    assert encoder.feature_shape == decoder.feature_shape == tuple(feats.shape[2:])
    # each half against the eager model: the encoder's features against model.encode, the decoder fed them against
    # the whole eager step on the images, over more frames than the window
    for exported in (encoder, decoder):
        report = check_export(tiny, exported, batch_size=2, frames=tiny.cfg.decoder.window + 2)
        assert report.passed, report.summary()
    assert set(report.max_abs_diff) >= {"joints_headset", "next_cache_keys_0"}
    metas = [{p.key: p.value for p in onnx.load(str(e.path)).metadata_props} for e in (encoder, decoder)]
    assert [m["epfv2.mode"] for m in metas] == ["encoder", "decoder"]
    assert metas[0]["epfv2.weights"] == metas[1]["epfv2.weights"]
    assert json.loads(metas[0]["epfv2.features"]) == list(decoder.feature_shape)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
@pytest.mark.parametrize("mode", ["clip", "stream", "encoder", "decoder"])
def test_a_gpu_export_passes_its_check_with_tf32_on_and_writes_the_cpu_graph(tiny, tmp_path, mode, monkeypatch):
    import copy

    from onnx import numpy_helper

    monkeypatch.setattr(torch.backends.cuda.matmul, "allow_tf32", True)  # what the check must turn off meanwhile
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", True)
    on_gpu = copy.deepcopy(tiny).cuda()
    cpu = export_onnx(tiny, tmp_path / "cpu.onnx", mode, frames=2 if mode == "clip" else None)
    gpu = export_onnx(on_gpu, tmp_path / "gpu.onnx", mode, frames=2 if mode == "clip" else None)
    report = check_export(on_gpu, gpu, batch_size=2, frames=None if mode == "clip" else tiny.cfg.decoder.window + 2)
    assert report.passed, report.summary()
    assert torch.backends.cuda.matmul.allow_tf32 and torch.backends.cudnn.allow_tf32  # restored
    graphs = [onnx.load(str(e.path)) for e in (cpu, gpu)]
    assert [n.op_type for n in graphs[0].graph.node] == [n.op_type for n in graphs[1].graph.node]
    assert [i.name for i in graphs[0].graph.input] == [i.name for i in graphs[1].graph.input]
    assert ({p.key: p.value for p in graphs[0].metadata_props} == {p.key: p.value for p in graphs[1].metadata_props})
    weights = [[(i.name, numpy_helper.to_array(i)) for i in g.graph.initializer] for g in graphs]
    assert len(weights[0]) == len(weights[1])
    for (name, value), (_, other) in zip(*weights):  # folded constants computed on each device: float32 rounding apart
        assert other.dtype == value.dtype and other.shape == value.shape, name
        np.testing.assert_allclose(other, value, rtol=1e-5, atol=1e-6, err_msg=name)


def test_split_export_refuses_what_it_cannot_split(tiny, tmp_path):
    from epfv2_zoo.export.quantize import calibration_feeds, quantize_export

    baseline = create_model("epfv1-small").eval()
    for mode in ("encoder", "decoder"):
        with pytest.raises(ValueError, match="runs its image encoder inside its step"):
            export_onnx(baseline, tmp_path / "x.onnx", mode)
    with pytest.raises(ValueError, match="decoder mode exports one frame"):
        export_onnx(tiny, tmp_path / "x.onnx", "decoder", frames=4)
    decoder = export_onnx(tiny, tmp_path / "decoder.onnx", "decoder")
    with pytest.raises(ValueError, match="not quantised"):
        calibration_feeds(decoder.path, [])
    with pytest.raises(ValueError, match="not quantised"):  # hand-made feeds as well
        quantize_export(decoder.path, tmp_path / "d_int8.onnx", [{}])
    encoder = export_onnx(tiny, tmp_path / "encoder.onnx", "encoder")
    with pytest.raises(ValueError, match="images must be"):  # calibration frames of another size
        calibration_feeds(encoder.path, [(np.zeros((2, 2, 1, 32, 40), np.float32), np.zeros((2, 4, 4)))])
    with pytest.raises(ValueError, match=r"images=None only with features= and validate=False"):
        tiny.forward_step(None, None, None, tiny.init_stream_state(1))
    # the CLI refuses before it exports
    assert main(["export", "epfv2-tiny", "--out", str(tmp_path / "d.onnx"), "--mode", "decoder", "--random-weights",
                 "--quantize", "int8"]) == 2
    assert not (tmp_path / "d.onnx").exists()


def test_cli_split_export_pairs_up_with_random_weights(tmp_path):
    """Two calls with --random-weights build the same weights, so their encoder (here int8) and decoder pair up."""
    from epfv2_zoo.runtime import OnnxTracker

    common = ["--random-weights", "--no-check"]
    assert main(["export", "epfv2-tiny", "--out", str(tmp_path / "enc.onnx"), "--mode", "encoder", "--quantize",
                 "int8", *common]) == 0
    assert main(["export", "epfv2-tiny", "--out", str(tmp_path / "dec.onnx"), "--mode", "decoder", *common]) == 0
    tracker = OnnxTracker(tmp_path / "dec.onnx", encoder=tmp_path / "enc_int8.onnx")
    out = tracker.step(np.full((2, 1, 64, 80), 0.5, np.float32), np.eye(4))
    assert out.joints_headset.shape == (1, 26, 3) and np.isfinite(out.joints_headset).all()


def test_cli_export_with_random_weights(tmp_path, capsys):
    out = tmp_path / "tiny.onnx"
    rc = main(["export", "epfv2-tiny", "--out", str(out), "--mode", "clip", "--frames", "2", "--random-weights"])
    text = capsys.readouterr()
    assert rc == 0, text.out
    assert out.is_file()
    assert "max abs diff" in text.out and "onnxruntime" in text.out and "PASS" in text.out
    assert "random weights" in text.err


def test_cli_bench_latency_quick(tmp_path, capsys):
    out = tmp_path / "latency.json"
    assert main(["bench", "latency", "--quick", "--threads", "1", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Plain PyTorch (ours / paper)" in text and "ONNX CPU" in text and "GEMM peak" in text
    result = json.loads(out.read_text())
    row = result["models"][0]
    assert row["model"] == "epfv2-tiny" and result["gemm_peak_gflops"] > 0
    assert row["eager_fp32_ms"] > 0 and row["onnx_cpu_ms"] > 0 and row["flops_per_frame"] > 0
    assert 0 < row["fraction_of_peak"]
    # int8, the torch-free runtime beside its bare session, the decoder step's FLOPs and profiler breakdown, and the
    # CPU features printed beside the rows
    assert row["onnx_int8_ms"] > 0 and row["runtime_step_ms"] > 0 and row["session_run_ms"] > 0
    assert row["decoder_step_flops"] > 0 and {"validation", "query"} <= {b["name"] for b in row["decoder_breakdown"]}
    assert "int8 (ours, QDQ)" in text and "OnnxTracker.step" in text and result["cpu_features"] in text
    # the decoder step as the decoder-mode export (features as inputs) gives the eager step's outputs, timed beside it
    assert row["decoder_step_onnx_ms"] > 0 and row["decoder_step_onnx_diff"] < 1e-4 and "KV step, onnxruntime" in text


def test_decoder_step_benchmark_times_the_decoder_export_bare_and_through_the_runtime():
    from epfv2_zoo.bench.decoder_step import DecoderStepReport, format_report, profile_step

    p = profile_step("epfv2-tiny", peak_gflops=50.0, warmup=1, repeats=3, profiled=2, compiled=False)
    assert p.step_ms > 0 and p.onnx_ms > 0 and p.runtime_ms > 0 and p.tracker_ms > 0
    assert p.onnx_max_diff < 1e-4  # both the bare session and OnnxTracker.step give the eager step's outputs
    report = DecoderStepReport(cpu="cpu", threads=1, gemm_peak_gflops=50.0, profiles=[p])
    assert "through the eager tracker" in format_report(report) and "nan" not in format_report(report)


def test_batched_streams_benchmark_times_every_batch_on_both_paths():
    from epfv2_zoo.bench.batched_streams import format_report, run

    report = run("epfv2-tiny", batches=(1, 3), repeats=2, warmup=1, log=lambda _: None)
    assert [r.batch for r in report.rows] == [1, 3]
    assert all(r.eager_ms > 0 and r.onnx_ms > 0 for r in report.rows)
    assert report.rows[1].per_stream(report.rows[1].eager_ms) == report.rows[1].eager_ms / 3
    text = format_report(report)
    assert "per stream" in text and len(text.splitlines()) == 6
    with pytest.raises(ValueError, match="batch sizes must be positive"):
        run("epfv2-tiny", batches=(0,))
