"""bench/ab.py: two versions of rasterjit alternating in one process (untimed here)."""
from __future__ import annotations

import re

import ab


def test_a_revision_git_does_not_know_is_an_error_naming_it(capsys):
    assert ab.main(["no-such-revision"]) == 2
    assert "no-such-revision" in capsys.readouterr().err


def test_head_against_the_worktree_prints_both_medians_and_their_ratio(capsys):
    assert ab.main(["HEAD", "--size", "64x48", "--rounds", "2", "--frames", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"A HEAD ([0-9.]+)  B worktree ([0-9.]+)  B/A ([0-9.]+)", out)
    assert m, out
    a, b, ratio = (float(v) for v in m.groups())
    assert a > 0 and b > 0 and abs(ratio - b / a) < 0.01 * ratio + 1e-3
