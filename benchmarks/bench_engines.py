"""Engine benchmark: `python benchmarks/bench_engines.py [--json FILE] [--no-studies]`.

The same as `reactionless bench`: microseconds per 1 kHz step of the 6-DOF robot
for the reference (Python) engine, the compiled engine and the floor (Pinocchio's
own calls), measured side by side in one process, and the wall time of the two
50-terrain studies. Figures go to docs/benchmarks.md.
"""

from reactionless.cli import main

if __name__ == "__main__":
    import sys

    raise SystemExit(main(["bench", *sys.argv[1:]]))
