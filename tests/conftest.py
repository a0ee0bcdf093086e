"""Headless rendering for every test: select EGL before any test module imports mujoco. And the zoo's tiny
checkpoint folders, shared by the zoo tests."""

import pytest

import hifics_sim  # noqa: F401


# The zoo's tiny random-weight checkpoints (tests/zoo_models.py), each written once per session for every
# test module that loads it; transformers is imported only by the tests that ask for one.
def _zoo_folder(tmp_path_factory, name: str) -> str:
    pytest.importorskip("transformers", reason="the zoo grounders need transformers: pip install -e '.[zoo]'")
    import zoo_models

    return getattr(zoo_models, f"save_{name}")(tmp_path_factory.mktemp(name))


@pytest.fixture(scope="session")
def sam_dir(tmp_path_factory):
    return _zoo_folder(tmp_path_factory, "sam")


@pytest.fixture(scope="session")
def dino_dir(tmp_path_factory):
    return _zoo_folder(tmp_path_factory, "grounding_dino")


@pytest.fixture(scope="session")
def owl_dir(tmp_path_factory):
    return _zoo_folder(tmp_path_factory, "owlv2")


@pytest.fixture(scope="session")
def clipseg_dir(tmp_path_factory):
    return _zoo_folder(tmp_path_factory, "clipseg")


@pytest.fixture(scope="session")
def florence2_dir(tmp_path_factory):
    return _zoo_folder(tmp_path_factory, "florence2")
