"""Benchmark harnesses over the library (never imported by a library layer): evaluation of weights on the
synthetic benchmark (:mod:`epfv2_zoo.bench.evaluate`)."""
