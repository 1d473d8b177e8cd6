"""rasterjit's benchmarks, run from the source checkout's root (they are not installed):

    python3 -m bench.peers --quick      # or: python3 bench/peers.py --quick
    python3 -m bench.tradeoff --quick
    python3 -m bench.ab HEAD~1

Either way the checkout's own ``rasterjit`` is the one measured (see bench/README.md)."""
