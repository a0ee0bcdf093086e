"""Speed and cost measurements: each module is a script, ``python -m benchmarks.perf.NAME --help``."""
