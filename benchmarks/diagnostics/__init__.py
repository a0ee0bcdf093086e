"""Grounder and grasp quality diagnostics: each module is a script, ``python -m benchmarks.diagnostics.NAME --help``."""
