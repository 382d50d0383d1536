"""Run every benchmark in bench/ (bench_*.py) one after another and print their tables.

Benchmarks print their own figure and their anchor's, measured in the same run; nothing
here asserts a time. Exit code is non-zero if a benchmark script itself failed.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    scripts = sorted(HERE.glob("bench_*.py"))
    only = sys.argv[1:]
    if only:
        scripts = [s for s in scripts if any(o in s.name for o in only)]
    failed = []
    for script in scripts:
        print(f"\n=== {script.name} ===", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(script)])
        print(f"--- {script.name}: exit {rc}, {time.monotonic() - t0:.1f} s wall", flush=True)
        if rc != 0:
            failed.append(script.name)
    if failed:
        print("failed: " + ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
