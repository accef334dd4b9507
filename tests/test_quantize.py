"""int8 export: onnxruntime static QDQ quantisation of the bundled model, calibrated on synthetic frames of its rig,
changes its synthetic test MPJPE by at most 0.3 cm and runs in the torch-free runtime; the CLI writes it."""

from __future__ import annotations

import dataclasses

import onnx
import pytest

from epfv2_zoo.evaluation.synthetic import synthetic_config_of_recipe
from epfv2_zoo.bench.quantization import streamed_metrics
from epfv2_zoo.cli import main
from epfv2_zoo.export.onnx_export import export_onnx
from epfv2_zoo.export.quantize import (DEFAULT_KEEP_FLOAT, between_convolutions, calibration_feeds, quantize_export,
                                       synthetic_calibration)
from epfv2_zoo.hub import load


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    model = load("epfv2-small-synth")
    root = tmp_path_factory.mktemp("int8")
    fp32 = export_onnx(model, root / "small.onnx", "stream").path
    feeds = calibration_feeds(fp32, synthetic_calibration(model))  # the defaults: 4 sequences, 64 feeds
    int8 = quantize_export(fp32, root / "small_int8.onnx", feeds)
    return model, fp32, int8


def test_int8_costs_at_most_0_3_cm_on_the_bundled_model(pair):
    model, fp32, int8 = pair
    cfg, _ = synthetic_config_of_recipe("synthetic_small")
    cfg = dataclasses.replace(cfg, test_sequences=3)
    ref, _ = streamed_metrics(fp32, cfg, model.skeleton)
    q, _ = streamed_metrics(int8.path, cfg, model.skeleton)
    assert abs(q["mpjpe"] - ref["mpjpe"]) <= 0.3, (q["mpjpe"], ref["mpjpe"])
    assert abs(q["pa_mpjpe"] - ref["pa_mpjpe"]) <= 0.3


def test_the_int8_file_is_quantised_where_it_should_be(pair):
    _, fp32, int8 = pair
    graph = onnx.load(str(int8.path))
    ops = {n.op_type for n in graph.graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    meta = {p.key: p.value for p in graph.metadata_props}
    assert meta["epfv2.mode"] == "stream" and "epfv2.rig" in meta and '"kept_float": ["MatMul"]' in meta[
        "epfv2.quantization"]
    assert int8.kept_float == DEFAULT_KEEP_FLOAT and int8.calibration_feeds == 64
    # The backbone's activations and residual Adds read int8 (a DequantizeLinear in front of them, which onnxruntime
    # folds into QLinearConv / QLinearAdd), so no float conversion sits between two int8 convolutions; the decoder's
    # Adds (its residual stream) stay float32.
    producer = {out: n for n in graph.graph.node for out in n.output}

    def reads_int8(node):
        return all(producer.get(i) is not None and producer[i].op_type == "DequantizeLinear" for i in node.input)

    between = [n for n in graph.graph.node
               if n.op_type in ("Relu", "Add", "MaxPool") and n.name.startswith("/backbone/")]
    assert "MaxPool" in {n.op_type for n in between}
    decoder_adds = [n for n in graph.graph.node if n.op_type == "Add" and "cross_attn" in n.name]
    assert between and all(reads_int8(n) for n in between)
    assert decoder_adds and not any(reads_int8(n) for n in decoder_adds)
    with pytest.raises(ValueError, match="keep_float names no node"):
        quantize_export(fp32, fp32.with_name("x.onnx"), [{}], keep_float=["NoSuchOp"])


def test_between_convolutions_follows_the_data_from_the_convolutions():
    from onnx import TensorProto, helper

    w = helper.make_tensor("w", TensorProto.FLOAT, [1, 1, 1, 1], [1.0])
    nodes = [
        helper.make_node("Conv", ["x", "w"], ["c1"], name="conv1"),
        helper.make_node("Relu", ["c1"], ["r1"], name="relu1"),
        helper.make_node("Identity", ["r1"], ["i1"], name="identity"),
        helper.make_node("Conv", ["i1", "w"], ["c2"], name="conv2"),
        helper.make_node("Add", ["c2", "i1"], ["a1"], name="residual"),  # conv + skip: int8 on both sides
        helper.make_node("MatMul", ["a1", "m"], ["mm"], name="matmul"),  # kept float
        helper.make_node("Add", ["mm", "a1"], ["a2"], name="after_matmul"),  # one input float: stays float
        helper.make_node("Relu", ["a2"], ["y"], name="relu2"),
    ]
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 1, 2, 2]),
                                           helper.make_tensor_value_info("m", TensorProto.FLOAT, [2, 2])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)], initializer=[w])
    assert between_convolutions(graph) == {"relu1", "residual"}
    assert between_convolutions(graph, excluded=["conv2"]) == {"relu1"}  # a float conv's output is float


def test_int8_encoder_beside_the_float_decoder_costs_at_most_0_3_cm(pair, tmp_path):
    """A split deployment quantises the backbone only (the decoder half is refused: test_export.py)."""
    model, fp32, _ = pair
    encoder = export_onnx(model, tmp_path / "encoder.onnx", "encoder").path
    decoder = export_onnx(model, tmp_path / "decoder.onnx", "decoder").path
    feeds = calibration_feeds(encoder, synthetic_calibration(model))
    int8 = quantize_export(encoder, tmp_path / "encoder_int8.onnx", feeds)
    assert int8.kept_float == () and int8.calibration_feeds == 64  # the backbone has no MatMul to keep in float
    graph = onnx.load(str(int8.path))
    assert any(n.op_type == "DequantizeLinear" and "conv" in n.name.lower() for n in graph.graph.node)
    cfg, _ = synthetic_config_of_recipe("synthetic_small")
    cfg = dataclasses.replace(cfg, test_sequences=3)
    ref, _ = streamed_metrics(fp32, cfg, model.skeleton)
    q, _ = streamed_metrics(decoder, cfg, model.skeleton, encoder=int8.path)
    assert abs(q["mpjpe"] - ref["mpjpe"]) <= 0.3, (q["mpjpe"], ref["mpjpe"])


def test_export_cli_writes_the_int8_file(tmp_path):
    out = tmp_path / "small.onnx"
    assert main(["export", "epfv2-small-synth", "--out", str(out), "--mode", "stream", "--no-check",
                 "--quantize", "int8"]) == 0
    assert (tmp_path / "small_int8.onnx").is_file()


def test_bench_quantization_times_the_split_deployment_beside_the_stream_file():
    from epfv2_zoo.bench.quantization import run

    report = run(("epfv2-tiny",), (1,), accuracy=False, log=lambda _: None)
    (row,) = report.latency
    assert row.fp32_ms > 0 and row.int8_ms > 0 and row.split_ms > 0
    assert "split speed-up" in report.table()
