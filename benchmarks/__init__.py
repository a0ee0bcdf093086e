"""Measurements of the project, run from the repository root with ``python -m``.

- ``benchmarks.perf``: speed and cost (env step and render times, ``predict`` time, parallel speedup, soak).
- ``benchmarks.diagnostics``: grounder and grasp quality studies on held-out scenes.
- ``benchmarks.heldout``: the held-out scene seeds and defaults the scripts share.
"""
