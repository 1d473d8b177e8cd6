"""Shared fixtures, the Hypothesis profiles every test run uses, and the bounds-checked
rerun's place in the run (tests/checked_run.py).

``python3 -m pytest`` runs the ``default`` profile: derandomized (the examples of each test
are a function of the test alone) and without an example database, so every run, on every
clone, tries the same examples and passes or fails alike.  ``--hypothesis-profile=search``
is the longer random search: fresh random examples each run, ten times as many of them,
and the local ``.hypothesis/``
database, so a failure it finds is replayed first by the next search run (never by the
default run).  A failure prints the ``@reproduce_failure`` line and the seed to rerun it.
"""
from __future__ import annotations

from pathlib import Path

import checked_run
import pytest
from hypothesis import settings

import rasterjit as rj

HERE = Path(__file__).parent
#: How many times more examples the search profile tries than a test asks for.
SEARCH_FACTOR = 10

settings.register_profile("default", derandomize=True, database=None, print_blob=True)
settings.register_profile("search", derandomize=False, print_blob=True)
# --hypothesis-profile (Hypothesis's pytest plugin) loads another profile after this
settings.load_profile("default")


@pytest.hookimpl(trylast=True)   # after -k, -m and tests/hw's deselections
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    _search_factor(items)
    _checked_run_last(config, items)


def _search_factor(items: list[pytest.Item]) -> None:
    """Under the search profile, every Hypothesis test tries SEARCH_FACTOR times its
    ``max_examples`` (a test's own @settings value would win over any profile's)."""
    if settings.get_current_profile_name() != "search":
        return
    for item in items:
        test = getattr(item, "obj", None)
        own = getattr(test, "_hypothesis_internal_use_settings", None)
        if own is None or not hasattr(getattr(test, "hypothesis", None), "inner_test"):
            continue   # not a Hypothesis test
        test._hypothesis_internal_use_settings = settings(
            own, max_examples=own.max_examples * SEARCH_FACTOR)


def _checked_run_last(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The test that reads the bounds-checked rerun (checked_run) runs last, so that the
    rerun, started in the background, overlaps the rest of the suite."""
    checked = [item for item in items if item.nodeid.endswith(checked_run.TEST)]
    items[:] = [item for item in items if item not in checked] + checked
    config.stash[_CHECKED] = bool(checked)


_CHECKED = pytest.StashKey[bool]()


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Start the checked rerun at the first test past the link tests (tests/hw: their
    serial lines and QEMU boards keep time, so they run with the machine to themselves)."""
    path = item.path
    past_the_link = path.is_relative_to(HERE) and not path.is_relative_to(HERE / "hw")
    if item.config.stash.get(_CHECKED, False) and past_the_link:
        checked_run.start()


def pytest_sessionfinish(session: pytest.Session) -> None:
    checked_run.stop()


@pytest.fixture
def demo() -> rj.Scene:
    return rj.demo_scene()
