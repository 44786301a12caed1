#!/usr/bin/env python3
"""The largest difference of the d-q terminal currents (every `*.i_od`, `*.i_oq` column) of
two grid-sim runs' timeseries.csv, over the whole run and before time T.

Usage: compare_currents.py RUN_A/timeseries.csv RUN_B/timeseries.csv T

Prints the peak |current| of B, the largest difference (its time and column) and the largest
difference before T (docs/fmi.md, docs/performance.md: three-phase FMU runs against the
parameter files from the same flat start).
"""
import csv
import sys


def load(path):
    with open(path) as f:
        r = csv.reader(f)
        header = next(r)
        return header, [list(map(float, row)) for row in r]


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    ha, a = load(sys.argv[1])
    hb, b = load(sys.argv[2])
    before = float(sys.argv[3])
    cols = [c for c in ha if c.endswith((".i_od", ".i_oq"))]
    ia = [ha.index(c) for c in cols]
    ib = [hb.index(c) for c in cols]
    peak = max(abs(row[j]) for row in b for j in ib)
    worst, early = (0.0, 0.0, ""), 0.0
    for ra, rb in zip(a, b):
        for c, j, k in zip(cols, ia, ib):
            d = abs(ra[j] - rb[k])
            if d > worst[0]:
                worst = (d, ra[0], c)
            if ra[0] < before:
                early = max(early, d)
    print(f"peak {peak:.3f} A; largest difference {worst[0]:.4g} A at t = {worst[1]:.4f} s ({worst[2]}); before t = {before}: {early:.3g} A")


if __name__ == "__main__":
    main()
