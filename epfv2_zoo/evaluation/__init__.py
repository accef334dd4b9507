"""Evaluation as library code (plain torch, no Lightning): what ``epfv2 evaluate``, ``epfv2 demo`` and the benchmarks
measure a model with.

* :mod:`~epfv2_zoo.evaluation.baselines`: the floors a synthetic number is read against (the mean training pose; the
  image probes of clip-wise evaluation).
* :mod:`~epfv2_zoo.evaluation.streamed`: whole sequences streamed frame by frame through ``model.stream()`` (the
  KV-cache tracker a deployment runs), with the sequence's own, blank or another sequence's images.
* :mod:`~epfv2_zoo.evaluation.synthetic`: weights scored on the synthetic benchmark of their recipe (the rows of a
  model card).
"""
