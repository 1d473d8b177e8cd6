import pytest

import rasterjit as rj


@pytest.fixture
def demo() -> rj.Scene:
    return rj.demo_scene()
