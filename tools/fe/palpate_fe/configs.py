"""The tabulated grid and the CSV format shared with the Rust phantom model."""
import csv
import os

import numpy as np

HEADER = ["model", "strain", "h_mm", "diameter_mm", "K", "offset_mm", "depth_mm",
          "force_per_kpa_n"]
DEPTHS = [round(0.25 * i, 2) for i in range(1, 25)]  # 0.25 .. 6.00 mm
DIAMETERS = [3, 6, 9, 12, 15]
KS = ["2.8", "10", "rigid"]


def nodule_configs(k_order=KS):
    """(D, K) pairs: no nodule first, then each K in k_order over every D."""
    out = [(0, "1")]
    for k in k_order:
        out += [(D, k) for D in DIAMETERS]
    return out


def row(model, strain, h, D, K, offset, d, force_mn):
    """One CSV row; force_mn is the force in mN for E_bg = 1 kPa (so N = mN * 1e-3)."""
    return [model, strain, f"{h:g}", f"{D:g}", K, f"{offset:g}", f"{d:.2f}",
            f"{force_mn * 1e-3:.9e}"]


def write_rows(path, rows):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(HEADER)
        w.writerows(rows)


def read_rows(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        head = next(r)
        assert head == HEADER, head
        return [x for x in r]


def merge(paths, out):
    """Concatenate part tables (same header), sorted by the key columns."""
    rows = {}
    for p in paths:
        for x in read_rows(p):
            rows[tuple(x[:7])] = x
    korder = {"1": 0, "2.8": 1, "10": 2, "rigid": 3}
    smodel = {"small": 0, "large": 1, "large-ogden": 2}

    def key(x):
        return (x[0], smodel.get(x[1], 9), float(x[2]), float(x[3]), korder.get(x[4], 9),
                float(x[5]), float(x[6]))

    write_rows(out, sorted(rows.values(), key=key))
    return len(rows)


def lookup(path, **want):
    """The force_per_kpa_n of the row matching the given columns (strings or numbers)."""
    for x in read_rows(path):
        rec = dict(zip(HEADER, x))
        if all(_eq(rec[k], v) for k, v in want.items()):
            return float(rec["force_per_kpa_n"])
    return None


def _eq(a, b):
    try:
        return np.isclose(float(a), float(b))
    except ValueError:
        return str(a) == str(b)
