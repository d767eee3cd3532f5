"""Benchmarks: the whole pipeline per stage (``pipeline_bench``), the concept micro-benchmarks
(``micro.<concept>``: detect, grid, depth, stereo, reasoning, geometry, io) and the run-loop soak
(``soak``). Used by ``clearway bench``."""
