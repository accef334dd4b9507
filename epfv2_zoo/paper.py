"""The paper's figures (EgoPoseFormer v2), in one place: every comparison with the paper reads them from here.

Plain data, no imports beyond the standard library, so any layer may import it. Each table says where in the paper
it comes from and in which setting; None where the paper gives no number.

* Accuracy (EgoBody3M, ResNet-18 unless stated, cm; MPJVE cm per frame): :data:`ABLATIONS`, the rows of Table 1
  (the baselines and EPFv2), Table 2, the sequence-length and the backbone tables, keyed by the ablation study's
  variant names (:mod:`epfv2_zoo.bench.study`).
* Efficiency (supplementary): :data:`POSE_HEADS`, parameters and FLOPs of the pose heads; :data:`ATTENTION`, the
  layer-wise comparison of the spatial attention modules; :data:`LATENCY_MS`, per-frame latency on
  :data:`LATENCY_MACHINE`.
"""

from __future__ import annotations

from dataclasses import dataclass


# ------------------------------------------------------------------------------------------------ accuracy
@dataclass(frozen=True)
class PoseErrors:
    """A row of the paper (EgoBody3M, ResNet-18 unless stated), cm; None where the paper gives no number."""

    overall: float
    wrists: float | None = None
    legs: float | None = None
    mpjve: float | None = None
    shoulders: float | None = None
    feet: float | None = None


#: Table 1 (the authors' reproductions of the EgoBody3M LSTM model and EgoPoseFormer v1, and EPFv2 without / with
#: ALS: every column), Table 2 (rows 1-8), the sequence-length and the backbone tables, by the ablation study's
#: variant name.
ABLATIONS: dict[str, PoseErrors] = {
    "egobody3m_lstm": PoseErrors(5.18, 6.14, 8.40, 0.54, shoulders=2.80, feet=10.25),
    "epfv1": PoseErrors(4.75, 6.01, 7.95, 0.87, shoulders=2.72, feet=10.16),
    "kpt_head": PoseErrors(4.35, 6.02, 7.17),
    "no_temporal": PoseErrors(4.35, 6.04, 7.21),
    "no_projection_condition": PoseErrors(4.30, 5.96, 7.15),
    "learned_query": PoseErrors(4.39, 5.98, 7.34),
    "no_uncertainty": PoseErrors(4.25, 5.83, 7.00),
    "full": PoseErrors(4.17, 5.74, 6.91, 0.42, shoulders=2.38, feet=9.11),
    "als_no_lunc": PoseErrors(4.08, 5.07, 6.74),
    "als_lunc": PoseErrors(4.02, 4.99, 6.66, 0.42, shoulders=2.33, feet=8.69),
    "seq_len_2": PoseErrors(4.30),
    "backbone_resnet50": PoseErrors(4.03),
    "backbone_vit_base_patch16_dinov3": PoseErrors(3.96),
}


# ------------------------------------------------------------------------------------------------ efficiency
#: Supplementary, "Efficiency comparison with EgoBody3M": the pose estimation heads "assuming a shared backbone"
#: (input, frames and batch unstated), by architecture (``ModelConfig.architecture``).
POSE_HEADS: dict[str, dict[str, float]] = {
    "epfv2": {"params": 0.83e6, "flops": 10.52e9},
    "egobody3m_lstm": {"params": 14.96e6, "flops": 39.76e9},
}

#: Supplementary, layer-wise comparison of the spatial attention modules at C = 128, V = 2: per module, per layer
#: ``(params, FLOPs)``. Module keys: ``epfv1`` "(1) EPFv1 deformable attention w/ 16 queries, 16 reference points";
#: ``standard_16`` "(2) EPFv2 w/ 16 queries, standard attention"; ``epfv2`` "(3) EPFv2 w/ 1 query (final design)".
ATTENTION: dict[str, dict[str, tuple[int, int]]] = {
    "epfv1": {"sampling_offsets": (16_512, 32_768), "attention_weights": (8_256, 16_384),
              "value_proj": (16_512, 32_768), "output_proj": (16_512, 32_768), "fuse_mlp": (32_896, 32_768),
              "norm": (256, 0), "total": (90_944, 147_456)},
    "standard_16": {"q_proj": (16_512, 32_768), "k_proj": (16_512, 32_768), "v_proj": (16_512, 32_768),
                    "out_proj": (32_896, 524_288), "norm": (256, 0), "total": (82_688, 622_592)},
    "epfv2": {"q_proj": (16_512, 32_768), "k_proj": (16_512, 32_768), "v_proj": (16_512, 32_768),
              "out_proj": (32_896, 32_768), "norm": (256, 0), "total": (82_688, 131_072)},
}

#: Supplementary latency table, ms per frame, by registered model name. FP16 = half precision; ``trt0`` / ``trt5``:
#: TensorRT without / with CUDA graphs (the table's two TensorRT settings).
LATENCY_MS: dict[str, dict[str, float | str]] = {
    "epfv2-r18": {"label": "ResNet18", "pytorch": 9.8, "pytorch_fp16": 8.3, "onnx_cpu": 59.2,
                  "trt0": 3.3, "trt0_fp16": 1.6, "trt5": 1.3, "trt5_fp16": 1.0},
    "epfv2-mnv4s": {"label": "MobileNetV4S", "pytorch": 14.9, "pytorch_fp16": 13.3, "onnx_cpu": 23.8,
                    "trt0": 3.0, "trt0_fp16": 1.3, "trt5": 1.1, "trt5_fp16": 0.8},
}
#: The machine of :data:`LATENCY_MS`.
LATENCY_MACHINE = "Intel Xeon Platinum 8339HC CPU + NVIDIA A100 GPU"
