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


def test_readme_pictures_exist():
    text = (ROOT / "README.md").read_text()
    for name in ("docs/render.png", "docs/assets_seen.png", "docs/assets_novel-instance.png",
                 "docs/assets_novel-class.png", "docs/scene_level3.png", "docs/grasp_execution.png",
                 "docs/bench_sa_ga.png", "docs/bench_grounders_sa_ga.png"):
        assert name in text and (ROOT / name).is_file()
