"""Print the README's install-and-run command of one kind ("main" or "test").

The README marks each with an HTML comment on the line before its code block, e.g.
``<!-- command:test -->``; CI runs exactly that line.
"""

import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_command(kind: str, readme: Path = README) -> str:
    lines = readme.read_text().splitlines()
    marker = f"<!-- command:{kind} -->"
    for index, line in enumerate(lines):
        if line.strip() == marker:
            fence = lines[index + 1].strip()
            if not fence.startswith("```"):
                raise SystemExit(f"README: {marker} must be followed by a code block")
            return lines[index + 2].strip()
    raise SystemExit(f"README has no {marker}")


if __name__ == "__main__":
    print(readme_command(sys.argv[1]))
