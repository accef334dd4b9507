"""Torch-free streaming inference on an exported stream-mode ONNX file: numpy + onnxruntime only.

``from epfv2_zoo.runtime import OnnxTracker`` imports neither torch nor timm, so a deployment needs only
``onnxruntime`` and ``numpy``: ``OnnxTracker("model_stream.onnx").step(images, world_from_headset)`` behaves like
``model.stream().step(...)`` (the same outputs to 1e-4, the KV cache kept between calls; ``reset()`` starts a new
sequence). The rig the graph was exported with travels inside the file (its metadata); another calibration of the same
camera layout is a rig JSON file (:func:`rig_tensors`).

A split export (``epfv2 export NAME --mode encoder`` and ``--mode decoder``) runs as
``OnnxTracker("decoder.onnx", encoder="encoder.onnx").step(images, world_from_headset)``, or, with the backbone on
another engine, ``OnnxTracker("decoder.onnx").step(features=..., world_from_headset=...)`` where the features
``(B, V, L, C)`` are what :class:`OnnxEncoder` (or that engine) computes from the images.
"""

from epfv2_zoo.runtime.tracker import OnnxEncoder, OnnxStepOutput, OnnxTracker, check_images, rig_tensors

__all__ = ["OnnxEncoder", "OnnxStepOutput", "OnnxTracker", "check_images", "rig_tensors"]
