"""The harnesses behind ``epfv2 bench`` (:mod:`epfv2_zoo.commands.bench` lists them): streaming latency
(:mod:`~epfv2_zoo.bench.latency`), the ablation study (:mod:`~epfv2_zoo.bench.study`), int8 against fp32
(:mod:`~epfv2_zoo.bench.quantization`), the decoder step's profile (:mod:`~epfv2_zoo.bench.decoder_step`), batched
streams (:mod:`~epfv2_zoo.bench.batched_streams`), the loader throughput (:mod:`~epfv2_zoo.bench.loader_throughput`)
and the compiled tracker (:mod:`~epfv2_zoo.bench.compiled_tracker`); with what they time with
(:mod:`~epfv2_zoo.bench.timing`, :mod:`~epfv2_zoo.bench.cpu`) and where their progress goes
(:mod:`~epfv2_zoo.bench.progress`). Never imported by a library layer; it imports no command. Developer tools and
one-off experiments live in ``benchmarks/`` at the repository root."""
