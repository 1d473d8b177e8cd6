"""bench/ab.py: two versions of rasterjit alternating in one process (untimed here)."""
from __future__ import annotations

import re

from bench import ab


def test_a_revision_git_does_not_know_is_an_error_naming_it(capsys):
    assert ab.main(["no-such-revision"]) == 2
    assert "no-such-revision" in capsys.readouterr().err


def test_two_copies_of_the_worktree_print_both_medians_and_their_ratio(capsys):
    # the working tree against itself: no git history needed (a checkout may come without)
    argv = ["worktree", "worktree", "--size", "64x48", "--rounds", "2", "--frames", "1", "--no-progress"]
    assert ab.main(argv) == 0
    out = capsys.readouterr().out
    m = re.search(r"A worktree ([0-9.]+)  B worktree ([0-9.]+)  B/A ([0-9.]+)", out)
    assert m, out
    a, b, ratio = (float(v) for v in m.groups())
    assert a > 0 and b > 0 and abs(ratio - b / a) < 0.01 * ratio + 1e-3
