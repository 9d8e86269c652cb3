"""Run every ``benchmarks/bench_*.py`` script in turn with this interpreter.

Each script runs in its own process from the repository root, so one
benchmark's state never leaks into the next. Exits non-zero if any fails.
"""

import subprocess
import sys
import time
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent
REPO_ROOT = BENCH_DIR.parent


def main() -> int:
    scripts = sorted(BENCH_DIR.glob("bench_*.py"))
    if not scripts:
        print(f"no bench_*.py scripts in {BENCH_DIR.relative_to(REPO_ROOT)}/")
        return 0
    failed = []
    for script in scripts:
        name = script.relative_to(REPO_ROOT)
        print(f"=== {name}", flush=True)
        start = time.perf_counter()
        rc = subprocess.run([sys.executable, str(script)], cwd=REPO_ROOT).returncode
        elapsed = time.perf_counter() - start
        print(f"=== {name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {elapsed:.1f} s",
              flush=True)
        if rc != 0:
            failed.append(str(name))
    if failed:
        print(f"{len(failed)} of {len(scripts)} benchmarks failed: {', '.join(failed)}")
        return 1
    print(f"all {len(scripts)} benchmarks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
