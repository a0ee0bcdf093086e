"""hifics-bench statistics: intervals, paired comparisons, `compare` of two run folders, the protocol presets."""

import json
import math
import random

import numpy as np
import pytest
from test_bench import record

from assets import CATEGORIES, SPLITS
from hifics_sim.bench import BenchConfig, build_summary
from hifics_sim.bench.cli import build_parser, config_from_args, main
from hifics_sim.bench.compare import compare_runs
from hifics_sim.bench.plan import PROTOCOLS
from hifics_sim.bench.runner import BenchError, prepare_output
from hifics_sim.bench.stats import (
    bootstrap_mean_interval,
    episodes_for_half_width,
    paired_bootstrap_interval,
    sign_flip_p_value,
    wilson_interval,
)
from hifics_sim.bench.summary import compare_records

Z = 1.959963984540054
TINY = ["--levels", "1", "--categories", "fruit", "--objects", "seen", "--image-size", "160", "120", "--no-progress"]
TINY += ["--protocol", "quick"]


def wilson_closed_form(k, n):
    p = k / n
    centre = (p + Z**2 / (2 * n)) / (1 + Z**2 / n)
    half = Z / (1 + Z**2 / n) * math.sqrt(p * (1 - p) / n + Z**2 / (4 * n**2))
    return centre - half, centre + half


@pytest.mark.parametrize("successes, n", [(3, 10), (1, 4), (50, 100), (0, 20), (20, 20), (171, 180)])
def test_wilson_interval_matches_its_closed_form(successes, n):
    low, high = wilson_interval(successes, n)
    assert (low, high) == pytest.approx(wilson_closed_form(successes, n), abs=1e-12)
    assert 0 <= low <= successes / n <= high <= 1


def test_wilson_interval_reference_values_and_bad_input():
    assert wilson_interval(3, 10) == pytest.approx((0.1078, 0.6032), abs=1e-4)  # the textbook example
    assert wilson_interval(0, 10) == pytest.approx((0.0, Z**2 / (10 + Z**2)))  # no success: upper z²/(n+z²)
    with pytest.raises(ValueError, match="n must be a positive integer"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match=r"successes must be in \[0, n=5\]"):
        wilson_interval(6, 5)


def test_bootstrap_is_seeded_order_free_and_near_the_normal_interval():
    values = np.random.default_rng(0).choice([0.0, 25.0, 50.0, 75.0, 100.0], size=500)
    interval = bootstrap_mean_interval(values, seed=7)
    assert bootstrap_mean_interval(values[::-1].copy(), seed=7) == interval
    assert bootstrap_mean_interval(np.random.default_rng(1).permutation(values), seed=7) == interval
    assert bootstrap_mean_interval(values, seed=8) != interval
    half = Z * values.std(ddof=1) / math.sqrt(len(values))
    assert interval == pytest.approx((values.mean() - half, values.mean() + half), abs=0.1 * half)
    assert bootstrap_mean_interval([40.0] * 9, seed=0) == (40.0, 40.0)
    with pytest.raises(ValueError, match="non-empty"):
        bootstrap_mean_interval([], seed=0)


def test_episodes_for_half_width():
    assert episodes_for_half_width(50.0, 5.0) == math.ceil((Z * 50 / 5) ** 2) == 385
    assert episodes_for_half_width(0.0, 3.0) == 1
    with pytest.raises(ValueError, match="half_width must be positive"):
        episodes_for_half_width(10.0, 0.0)


def synthetic_records(grounder, sa, ga):
    """One record per (split, level, category, index) of a full 4-per-cell run, with the given scores."""
    cells = [(s, lvl, c, i) for s in SPLITS for lvl in (1, 2, 3) for c in CATEGORIES for i in range(4)]
    return [
        record(level, category, index, float(a), float(g), [a / 100], [1], grounder=grounder, split=split)
        for (split, level, category, index), a, g in zip(cells, sa, ga, strict=True)
    ]


def test_build_summary_intervals_ignore_record_order():
    rng = np.random.default_rng(3)
    records = synthetic_records("alpha", rng.choice([0, 50, 100], 180), rng.choice([0, 100], 180))
    config = BenchConfig(grounders=("alpha",))
    summary = build_summary(records, config, {"config": config.to_json()})
    shuffled = records[:]
    random.Random(1).shuffle(shuffled)
    assert build_summary(shuffled, config, {"config": config.to_json()}) == summary
    overall = summary["alpha"]["overall"]
    assert overall["sa_ci"][0] < overall["sa"] < overall["sa_ci"][1]
    assert overall["ga_ci"] == pytest.approx([100 * b for b in wilson_closed_form(int(overall["ga"] * 1.8), 180)])
    # different figures get different bootstrap seeds, so equal values need not give equal intervals
    assert summary["alpha"]["by_split"]["seen"]["overall"]["sa_ci"] != overall["sa_ci"]


def test_paired_test_finds_a_planted_difference_and_not_a_null_one():
    rng = np.random.default_rng(0)
    ga = rng.choice([0, 100], 180)
    sa_a = rng.choice([25, 50, 75, 100], 180)
    sa_b = sa_a.copy()
    sa_b[rng.permutation(180)[:72]] -= 25  # 72 of 180 episodes 25 points lower: A - B = 10 points exactly
    comparison = compare_records(
        synthetic_records("alpha", sa_a, ga), synthetic_records("beta", sa_b, ga), "alpha", "beta", SPLITS
    )
    sa = comparison["overall"]["sa"]
    assert comparison["overall"]["episodes"] == 180 and sa["diff"] == pytest.approx(10.0)
    assert sa["p"] < 0.01 and sa["ci"][0] > 0 and sa["ci"][0] < 10 < sa["ci"][1]
    assert comparison["overall"]["ga"] == {"diff": 0.0, "ci": [0.0, 0.0], "p": 1.0}
    assert set(comparison["by_split"]) == set(SPLITS) and comparison["by_split"]["seen"]["episodes"] == 60

    null_p = []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        sa_a = rng.choice([25, 50, 75], 180)
        sa_b = sa_a + rng.choice([-25, 0, 25], 180)  # symmetric noise (no clipping to bias it): no difference
        null = compare_records(
            synthetic_records("alpha", sa_a, ga), synthetic_records("beta", sa_b, ga), "alpha", "beta", SPLITS
        )
        null_p.append(null["overall"]["sa"]["p"])
    assert sum(p > 0.05 for p in null_p) >= 16, null_p


def test_paired_functions_agree_with_the_summary_and_reject_empty_input():
    diffs = np.array([10.0, -5.0, 20.0, 0.0, 15.0, 5.0])
    assert paired_bootstrap_interval(diffs, 1) == bootstrap_mean_interval(diffs, 1)
    assert sign_flip_p_value(diffs, 1) == sign_flip_p_value(diffs[::-1].copy(), 1)  # order-free
    assert sign_flip_p_value(np.zeros(5), 1) == 1.0
    assert sign_flip_p_value(np.full(30, 25.0), 1) == pytest.approx(1 / 5000)  # only the observed signs as extreme
    with pytest.raises(ValueError, match="non-empty"):
        sign_flip_p_value([], 1)


def test_a_run_compares_its_grounders_and_the_summary_keeps_them_apart():
    rng = np.random.default_rng(5)
    ga = rng.choice([0, 100], 180)
    records = synthetic_records("alpha", np.full(180, 100), ga) + synthetic_records("beta", np.full(180, 50), ga)
    config = BenchConfig(grounders=("alpha", "beta"))
    summary = build_summary(records[:-1], config, {"config": config.to_json()})  # beta's last episode missing
    [comparison] = summary["comparisons"]
    assert (comparison["a"], comparison["b"]) == ("alpha", "beta")
    assert comparison["overall"]["episodes"] == 179 and comparison["overall"]["sa"]["diff"] == 50.0
    from hifics_sim.bench.summary import grounder_sections
    from hifics_sim.bench.tables import table_markdown

    assert list(grounder_sections(summary)) == ["alpha", "beta"]
    assert "| `alpha` | `beta` | all | 179 | +50.0 | [+50.0, +50.0] | < 0.001 | +0.0 |" in table_markdown(summary)


def test_grounder_names_cannot_shadow_the_summary_keys():
    with pytest.raises(ValueError, match=r"grounder names \['comparisons'\] are reserved"):
        BenchConfig(grounders=("oracle", "comparisons"))


def test_compare_refuses_runs_that_differ_in_more_than_grounders(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    prepare_output(a, BenchConfig(grounders=("oracle",), seed=0, views=1), resume=False)
    prepare_output(b, BenchConfig(grounders=("hifics-sim",), seed=1, views=5), resume=False)
    with pytest.raises(BenchError, match=r"differ in more than their grounders.*seed: 0 -> 1; views: 1 -> 5$"):
        compare_runs(a, b)
    with pytest.raises(SystemExit) as exit_info:
        main(["compare", str(a), str(b)])
    assert exit_info.value.code == 2 and "seed: 0 -> 1; views: 1 -> 5" in capsys.readouterr().err
    with pytest.raises(BenchError, match="holds no benchmark run"):
        compare_runs(a, tmp_path / "missing")


def folder_state(folder):
    return {path.relative_to(folder): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.mark.parametrize(
    "options, expected",
    [
        ([], ("paper", 5, PROTOCOLS["paper"].episodes_per_cell)),  # the default
        (["--protocol", "paper"], ("paper", 5, PROTOCOLS["paper"].episodes_per_cell)),
        (["--protocol", "paper", "--views", "1", "--episodes-per-cell", "2"], ("paper", 1, 2)),  # explicit wins
        (["--protocol", "quick", "--views", "5"], ("quick", 5, 4)),
    ],
)
def test_protocol_presets_and_their_overrides(options, expected):
    config = config_from_args(build_parser().parse_args(options), ("oracle",))
    assert (config.protocol, config.views, config.episodes_per_cell) == expected
    assert PROTOCOLS["paper"].episodes_per_cell > PROTOCOLS["quick"].episodes_per_cell


def test_compare_two_real_runs(tmp_path, capsys):
    # 1 view: on this machine a worker's first 5-view reset takes about 100 s
    a, b = tmp_path / "a", tmp_path / "b"
    quick = ["--episodes-per-cell", "2", *TINY]
    assert main(["--grounder", "oracle", *quick, "--out", str(a)]) == 0
    printed = capsys.readouterr().out
    assert "oracle: SA 100.0 [100.0, 100.0]" in printed and "episodes per cell for SA +-3: 1, for GA +-5:" in printed
    assert json.loads((a / "config.json").read_text())["protocol"] == "quick"
    two = ["--grounder", "oracle", "grounding.oracle:OracleGrounder"]
    assert main([*two, *quick, "--protocol", "paper", "--views", "1", "--episodes-per-cell", "2", "--out", str(b)]) == 0
    capsys.readouterr()
    with pytest.raises(BenchError, match=r"protocol: 'quick' -> 'paper'"):
        compare_runs(a, b)  # the preset is part of the config, even with its settings overridden
    saved = json.loads((b / "config.json").read_text())
    (b / "config.json").write_text(json.dumps({**saved, "protocol": "quick"}))

    with (a / "results.jsonl").open("a") as results:
        results.write('{"cut short by a kil')  # compare reads, never repairs
    before = {folder: folder_state(folder) for folder in (a, b)}
    out = tmp_path / "comparison.json"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert {folder: folder_state(folder) for folder in (a, b)} == before
    assert f"A = {a}, B = {b}" in printed
    assert "| `A:oracle` | `B:oracle` | all | 2 | +0.0 | [+0.0, +0.0] | 1.000 |" in printed
    assert "| `A:oracle` | `B:grounding.oracle:OracleGrounder` | seen | 2 |" in printed
    result = json.loads(out.read_text())
    assert [(c["a"], c["b"]) for c in result["comparisons"]] == [
        ("A:oracle", "B:oracle"),
        ("A:oracle", "B:grounding.oracle:OracleGrounder"),
    ]
    assert result["comparisons"][0]["overall"]["sa"] == {"diff": 0.0, "ci": [0.0, 0.0], "p": 1.0}


def write_run(folder, config, records):
    prepare_output(folder, config, resume=False)
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def absent_twin(present):
    """The absent-target episode on a present one's scene: SA and GA 0 by the record's convention."""
    return {**present, "target_present": False, "sa": 0.0, "ga": 0.0, "no_target_correct": True}


def test_compare_pairs_present_targets_as_the_run_summary_does(tmp_path):
    cell = {"levels": (1,), "categories": ("fruit",), "objects": ("seen",), "episodes_per_cell": 2}
    config_a = BenchConfig(grounders=("alpha",), absent_share=1.0, **cell)
    config_b = BenchConfig(grounders=("beta",), absent_share=1.0, **cell)
    alpha = [record(1, "fruit", i, 100.0, 100.0, [1.0], [1], grounder="alpha") for i in range(2)]
    beta = [record(1, "fruit", i, 0.0, 0.0, [0.0], [1], grounder="beta") for i in range(2)]
    # each run writes a scene's present-target record before its absent-target one (plan order)
    write_run(tmp_path / "a", config_a, [r for present in alpha for r in (present, absent_twin(present))])
    write_run(tmp_path / "b", config_b, [r for present in beta for r in (present, absent_twin(present))])
    [comparison] = compare_runs(tmp_path / "a", tmp_path / "b")["comparisons"]
    both = BenchConfig(grounders=("alpha", "beta"), absent_share=1.0, **cell)
    records = [r for present in alpha + beta for r in (present, absent_twin(present))]
    [in_run] = build_summary(records, both, {"config": both.to_json()})["comparisons"]
    assert comparison["overall"]["episodes"] == in_run["overall"]["episodes"] == 2
    assert comparison["overall"]["sa"]["diff"] == in_run["overall"]["sa"]["diff"] == 100.0
    assert comparison["overall"]["ga"]["diff"] == 100.0

    # runs that differ only in their absent-target share are paired on their present-target episodes
    write_run(tmp_path / "c", BenchConfig(grounders=("beta",), **cell), beta)
    [comparison] = compare_runs(tmp_path / "a", tmp_path / "c")["comparisons"]
    assert comparison["overall"]["episodes"] == 2 and comparison["overall"]["sa"]["diff"] == 100.0


def test_resampling_holds_a_bounded_block_of_draws_whatever_the_episodes(monkeypatch):
    import tracemalloc

    from hifics_sim.bench import stats

    values = np.random.default_rng(0).choice([0.0, 100.0], 20_000)
    whole = (bootstrap_mean_interval(values, 1), sign_flip_p_value(values - 50, 2))
    monkeypatch.setattr(stats, "BLOCK_ELEMENTS", 1 << 16, raising=False)
    tracemalloc.start()  # numpy's arrays are traced too
    try:
        blocked = (bootstrap_mean_interval(values, 1), sign_flip_p_value(values - 50, 2))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert blocked == whole  # the same draws, block by block
    assert peak < 20e6  # at once, 2000 x 20,000 draws took 320 MB and 4999 x 20,000 sign flips 800 MB
