"""A/B and per-revision tools: each answers one question about one change (`python -m bench.diagnose.<name>`),
its results in out/diagnose (not in the tree); the maintained benchmarks are in bench/."""
