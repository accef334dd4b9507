"""Benchmark harnesses over the library (never imported by a library layer): the ablation study (:mod:`~epfv2_zoo.bench.study`), int8
against fp32 (:mod:`~epfv2_zoo.bench.quantization`), the loader throughput (:mod:`~epfv2_zoo.bench.loader_throughput`),
the prepared GPU check (:mod:`~epfv2_zoo.bench.gpu_check`) and the CPU's features every speed figure is printed with
(:mod:`~epfv2_zoo.bench.cpu`)."""
