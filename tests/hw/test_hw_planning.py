"""FramePlan: payloads re-cut for another packet size inside a frame still rebuild it exactly."""
from __future__ import annotations

import numpy as np
import pytest

from rasterjit.hw import protocol as P
from rasterjit.hw.coding import qoi_decode
from rasterjit.hw.planning import FramePlan


def apply(panel: np.ndarray, payload: bytes) -> None:
    x, y, w, h, coding = P.parse_rect_header(payload)
    data = payload[P.RECT_HEADER:]
    px = qoi_decode(data, w * h)[0] if coding == P.CODING_QOI else np.frombuffer(data, ">u2")
    panel[y:y + h, x:x + w] = np.asarray(px, np.uint16).reshape(h, w)


@pytest.mark.parametrize("seed, change", [(1, 0.02), (2, 0.3), (3, 1.0)])
def test_recut_and_resplit_rebuild_the_frame_and_keep_every_packet_within_its_size(seed, change):
    rng = np.random.default_rng(seed)
    ref = np.repeat(rng.integers(0, 65536, (64, 20), dtype=np.uint16), 4, axis=1)
    new = ref.copy()
    hit = rng.random(ref.shape) < change
    new[hit] = rng.integers(0, 65536, int(hit.sum()), dtype=np.uint16)
    plan = FramePlan(new, ref, 1024, True)
    panel = ref.copy()
    sizes = [1024, 200, 64, 500, 24, 1024, 90]
    i = 0
    while len(plan):
        plan.recut(sizes[i % len(sizes)])
        p = plan.take()
        assert len(p) <= plan.max_payload
        apply(panel, p)
        i += 1
        if i % 3 == 0:                    # sent, lost, resent shorter: the rest comes back later
            q = plan.resplit(p, 40)
            assert len(q) <= 40
            apply(panel, q)
    assert np.array_equal(panel, new)

