#!/usr/bin/env python3
"""Two run directories of the pipeline are the same run: every file bit for bit, except
`timing.csv` and the wall-clock columns (`us_per_step`, `wall_s`) of the metrics CSVs.

    scripts/same_run.py runs/a/embedded runs/b/embedded

Prints each difference and exits 1 on any; a refactor that changes no decision passes.
"""
import csv
import io
import sys
from pathlib import Path

CLOCK_COLUMNS = {"us_per_step", "wall_s"}
SKIP = {"timing.csv"}


def without_clock(text: str) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return rows
    keep = [i for i, h in enumerate(rows[0]) if h not in CLOCK_COLUMNS]
    return [[r[i] for i in keep if i < len(r)] for r in rows]


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    a, b = Path(sys.argv[1]), Path(sys.argv[2])
    for d in (a, b):
        if not d.is_dir():
            print(f"not a directory: {d}", file=sys.stderr)
            return 2
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    bad = 0
    for only, side in ((files_a - files_b, a), (files_b - files_a, b)):
        for p in sorted(only):
            print(f"only in {side}: {p}")
            bad += 1
    for p in sorted(files_a & files_b):
        if p.name in SKIP:
            continue
        x, y = (a / p).read_bytes(), (b / p).read_bytes()
        if x == y:
            continue
        if p.suffix == ".csv" and without_clock(x.decode()) == without_clock(y.decode()):
            continue
        print(f"differs: {p}")
        bad += 1
    print(f"{len(files_a & files_b)} files compared, {bad} differences")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
