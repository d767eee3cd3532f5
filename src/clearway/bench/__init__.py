"""Benchmarks: the whole pipeline per stage (``pipeline_bench``) and the concept micro-benchmarks
(``micro``). Used by ``clearway bench``."""
