"""The README's commands are the ones CI runs."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_readme_command():
    spec = importlib.util.spec_from_file_location("readme_command", ROOT / ".ci" / "readme_command.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.readme_command


def test_ci_runs_the_readme_test_command():
    readme_command = load_readme_command()
    command = readme_command("test")
    assert "pytest" in command and command.startswith("pip install")
    ci = (ROOT / ".ci" / "run").read_text()
    assert "readme_command.py test" in ci


def test_readme_has_a_main_command():
    assert load_readme_command()("main").startswith("pip install -e .")


def test_readme_and_docs_pictures_exist():
    import re

    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    pictures = 0
    for page in pages:
        for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text()):
            assert (page.parent / target).is_file(), f"{page.relative_to(ROOT)} shows {target}, which does not exist"
            pictures += 1
    assert "docs/render.png" in (ROOT / "README.md").read_text() and pictures >= 10


def test_readme_is_short_and_starts_with_install_run_and_plug_in():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    headings = [line for line in text.splitlines() if line.startswith("## ")]
    assert headings[:3] == ["## Install", "## Run", "## Plug in your grounder"]
