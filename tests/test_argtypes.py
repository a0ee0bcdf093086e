"""The command lines' argparse types: a bad value is one sentence naming the option and what it wants,
never argparse's "invalid _positive_int value" (the Python function's name)."""

from __future__ import annotations

import pytest

from hifics_sim.bench.cli import build_parser as bench_parser
from hifics_sim.cli import build_parser as sim_parser


def _refusal(parser, argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--batch-size", "abc"], "argument --batch-size: 'abc' is not a positive integer"),
        (["--batch-size", "0"], "argument --batch-size: '0' is not a positive integer"),
        (["--workers", "1.5"], "argument --workers: '1.5' is not a positive integer"),
        (["--seed", "x"], "argument --seed: 'x' is not a non-negative integer"),
        (["--max-errors", "-1"], "argument --max-errors: '-1' is not a non-negative integer"),
        (["--timeout", "soon"], "argument --timeout: 'soon' is not a positive number"),
        (["--timeout", "nan"], "argument --timeout: 'nan' is not a positive number"),
        (["--video", "some"], "argument --video: expected a number of videos or 'failures', got 'some'"),
        (["--levels", "two"], "argument --levels: level must be 1, 2 or 3, got two"),
        (["--image-size", "640", "tall"], "argument --image-size: 'tall' is not a positive integer"),
    ],
)
def test_hifics_bench_says_what_a_bad_number_should_be(argv, said, capsys):
    line = _refusal(bench_parser(), argv, capsys)
    assert line == f"hifics-bench: error: {said}"


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["render", "--out", "x.png", "--level", "x"], "argument --level: level must be 1, 2 or 3, got x"),
        (["conditions", "--out", "x.png", "--columns", "many"], "argument --columns: 'many' is not a positive integer"),
    ],
)
def test_hifics_sim_says_what_a_bad_number_should_be(argv, said, capsys):
    line = _refusal(sim_parser(argv), argv, capsys)
    assert line.endswith(said) and "_positive_int" not in line and "_level" not in line


def test_good_values_still_parse():
    args = bench_parser().parse_args(["--batch-size", "4", "--seed", "0", "--timeout", "2.5", "--video", "failures"])
    assert (args.batch_size, args.seed, args.timeout, args.video) == (4, 0, 2.5, "failures")
    assert bench_parser().parse_args(["--video", "3", "--levels", "1", "3"]).levels == [1, 3]
