"""``hifics-bench``: the paper's protocol (levels x categories, SA/GA, IoU) run in simulation, in parallel.

``run_benchmark(BenchConfig(grounders=("oracle",)), Path("out"))`` runs it from Python; the reports
are pure functions of results.jsonl (``build_summary``, ``table_markdown``, ``write_plots``);
``compare_runs(Path("a"), Path("b"))`` pairs the episodes of two finished runs.
"""

from hifics_sim.bench.compare import compare_runs
from hifics_sim.bench.errors import BenchError, OutputWriteError
from hifics_sim.bench.plan import DEFAULT_GROUNDERS, BenchConfig, Episode, episode_seed, plan_episodes
from hifics_sim.bench.results import read_results
from hifics_sim.bench.runner import Execution, resolve_grounders, run_benchmark, write_reports
from hifics_sim.bench.summary import build_summary
from hifics_sim.bench.tables import table_markdown

__all__ = [
    "DEFAULT_GROUNDERS",
    "BenchConfig",
    "BenchError",
    "Episode",
    "Execution",
    "OutputWriteError",
    "build_summary",
    "compare_runs",
    "episode_seed",
    "plan_episodes",
    "read_results",
    "resolve_grounders",
    "run_benchmark",
    "table_markdown",
    "write_reports",
]
