"""MkDocs hook: ``<!-- cli: PROGRAM [SUBCOMMAND] -->`` in a page becomes that command's ``--help``, from its argparse parser.

So the reference can never disagree with the code: the text is the parser's own, made at build time.
"""

from __future__ import annotations

import argparse
import os
import re

MARKER = re.compile(r"<!-- cli: ([\w-]+)(?: ([\w-]+))? -->")


def _subcommand(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    for action in parser._actions:  # argparse keeps subparsers only here
        if isinstance(action, argparse._SubParsersAction) and name in action.choices:
            return action.choices[name]
    raise KeyError(f"{parser.prog} has no subcommand {name!r}")


def command_help(program: str, subcommand: str | None) -> str:
    os.environ["COLUMNS"] = "86"  # argparse wraps to the terminal: one width for every build
    if program == "hifics-sim":
        from hifics_sim.cli import build_parser

        parser = build_parser([subcommand] if subcommand else [])
        return (_subcommand(parser, subcommand) if subcommand else parser).format_help()
    if program == "hifics-bench" and subcommand == "compare":
        from hifics_sim.bench.compare import build_parser as build_compare_parser

        return build_compare_parser().format_help()
    if program == "hifics-bench" and subcommand == "report":
        from hifics_sim.bench.cli import build_report_parser

        return build_report_parser().format_help()
    if program == "hifics-bench" and subcommand is None:
        from hifics_sim.bench.cli import build_parser as build_bench_parser

        return build_bench_parser().format_help()
    raise KeyError(f"no such command: {program} {subcommand or ''}")


def _hifics_sim_subcommands() -> set[str]:
    from hifics_sim.cli import build_parser

    parser = build_parser()
    return {
        name for action in parser._actions if isinstance(action, argparse._SubParsersAction) for name in action.choices
    }


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    documented = {(program, subcommand) for program, subcommand in MARKER.findall(markdown)}
    if page.file.src_uri == "reference/cli.md":
        # A new subcommand without a section here fails the (strict) build instead of going unlisted.
        missing = sorted(name for name in _hifics_sim_subcommands() if ("hifics-sim", name) not in documented)
        if missing:
            raise ValueError(f"docs/reference/cli.md lacks a section for hifics-sim {', '.join(missing)}")
    return MARKER.sub(lambda match: "```text\n" + command_help(*match.groups()).rstrip() + "\n```", markdown)
