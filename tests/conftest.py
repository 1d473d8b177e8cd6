"""Shared fixtures, and the Hypothesis profiles every test run uses.

``python3 -m pytest`` runs the ``default`` profile: derandomized (the examples of each test
are a function of the test alone) and without an example database, so every run, on every
clone, tries the same examples and passes or fails alike.  ``--hypothesis-profile=search``
is the longer random search: fresh random examples each run, ten times as many of them,
and the local ``.hypothesis/``
database, so a failure it finds is replayed first by the next search run (never by the
default run).  A failure prints the ``@reproduce_failure`` line and the seed to rerun it.
"""
from __future__ import annotations

import pytest
from hypothesis import settings

import rasterjit as rj

#: How many times more examples the search profile tries than a test asks for.
SEARCH_FACTOR = 10

settings.register_profile("default", derandomize=True, database=None, print_blob=True)
settings.register_profile("search", derandomize=False, print_blob=True)
# --hypothesis-profile (Hypothesis's pytest plugin) loads another profile after this
settings.load_profile("default")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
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


@pytest.fixture
def demo() -> rj.Scene:
    return rj.demo_scene()
