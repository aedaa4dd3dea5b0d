"""The benchmarks (run from the repository root: `python -m bench.<name>`); bench/diagnose holds A/B and
per-revision tools. Not part of the installed package (setup.py excludes it)."""
