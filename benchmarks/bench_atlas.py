"""Wall time of `monitorgp atlas --quick` (or the full atlas) from an empty store, as a user runs it.

The command runs in a fresh temporary directory (a new results.db, nothing cached) with the given
workers; the figure printed is its wall time, with a target (two minutes for --quick on
two cores) beside it as a ratio.

    python benchmarks/bench_atlas.py [--workers 2] [--full]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

QUICK_TARGET_SECONDS = 120.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--full", action="store_true", help="The full atlas instead of --quick.")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        command = [sys.executable, "-m", "monitorgp", "atlas", "--db", str(Path(folder) / "results.db"),
                   "--out", str(Path(folder) / "atlas"), "--workers", str(args.workers)]
        if not args.full:
            command.append("--quick")
        started = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True)
        seconds = time.perf_counter() - started
    if done.returncode != 0:
        sys.exit(done.stderr)
    out = {"atlas": "full" if args.full else "quick", "workers": args.workers, "wall_seconds": round(seconds, 1)}
    if not args.full:
        out["share_of_the_two_minute_target"] = round(seconds / QUICK_TARGET_SECONDS, 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
