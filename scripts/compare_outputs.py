"""Compare two folders written by scripts/snapshot_outputs.sh, number by number.

For every JSON file present in both folders, every number (recursively) is
compared; wall-clock figures (keys containing "time", "wall", "realtime",
"timing") are left out, and so are strings that name files. Prints one row
per file: bit-for-bit or the largest relative difference and where it is,
plus keys that only one side has. Exit 0 when every file is within --rtol
(|a - b| <= rtol max(|a|, |b|) + atol, rtol 1e-12 and atol 1e-14 by default:
numbers below 1e-14 in SI units or as ratios are round-off by construction,
such as a 1e-10 m closure error or a 1e-17 relative eigenvalue), else 1. Files whose
name contains "_sampled" are reported but not judged (a sampled run is
reproducible only bit for bit: docs/design.md). Usage:

    python scripts/compare_outputs.py BEFORE_DIR AFTER_DIR [--rtol 1e-12]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

SKIP_WORDS = ("time", "wall", "realtime", "timing", "files", "path", "outputs")


def _skip(key: str) -> bool:
    return any(w in key.lower() for w in SKIP_WORDS)


def _walk(a, b, path, out, only):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if _skip(str(k)):
                continue
            if k not in a or k not in b:
                only.append(f"{path}/{k} only in {'after' if k in b else 'before'}")
                continue
            _walk(a[k], b[k], f"{path}/{k}", out, only)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            only.append(f"{path}: lengths {len(a)} and {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            _walk(x, y, f"{path}[{i}]", out, only)
    elif isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or a is None or b is None:
        if a != b:
            only.append(f"{path}: {a!r} -> {b!r}")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        out.append((path, float(a), float(b)))


def compare(before: Path, after: Path, rtol: float, atol: float) -> int:
    failed = 0
    for fa in sorted(before.glob("*.json")):
        fb = after / fa.name
        if not fb.exists():
            print(f"{fa.name}: missing in {after}")
            failed += 1
            continue
        nums, only = [], []
        _walk(json.loads(fa.read_text()), json.loads(fb.read_text()), "", nums, only)
        worst, where, beyond = 0.0, "", 0
        for path, x, y in nums:
            if x == y or (math.isnan(x) and math.isnan(y)):
                continue
            d = abs(x - y) / max(abs(x), abs(y))
            if d > worst:
                worst, where = d, f"{path}: {x!r} -> {y!r}"
            beyond += abs(x - y) > atol and d > rtol
        judged = "_sampled" not in fa.name
        ok = beyond == 0 and not [o for o in only if "only in before" in o or "->" in o]
        exact = all(x == y for _, x, y in nums)
        verdict = "bit for bit" if exact else f"max rel diff {worst:.2e} at {where}; {beyond} beyond the tolerances"
        status = ("ok" if ok else "DIFFERS") if judged else "not judged (sampled)"
        print(f"{fa.name}: {status}: {verdict} ({len(nums)} numbers)")
        for o in only:
            print(f"    {o}")
        failed += judged and not ok
    return 1 if failed else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--rtol", type=float, default=1e-12, help="relative tolerance (default 1e-12)")
    p.add_argument("--atol", type=float, default=1e-14,
                   help="absolute tolerance, for numbers that are round-off themselves (default 1e-14)")
    a = p.parse_args(argv)
    for d in (a.before, a.after):
        if not d.is_dir():
            print(f"compare_outputs: {d} is not a folder", file=sys.stderr)
            return 2
    return compare(a.before, a.after, a.rtol, a.atol)


if __name__ == "__main__":
    sys.exit(main())
