"""Command line: python -m palpate_fe {validate,table,merge,point,ci} ...

Forces are printed and tabulated per kPa of background Young's modulus (newtons for
E_bg = 1 kPa, R = 4 mm, lengths in mm)."""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from . import configs as cf
from .api import curve


def _commit():
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                              capture_output=True, text=True).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def cmd_validate(a):
    from .validate import run
    parts = tuple(a.only.split(",")) if a.only else ("halfspace", "dimitriadis", "width",
                                                      "small", "large")
    return 0 if run(quick=a.quick, json_path=a.json, parts=parts) else 1


def cmd_table(a):
    """Tabulate a set of configurations into a part CSV, with a JSON of run facts."""
    t0 = time.time()
    if a.configs:
        confs = [(float(x.split(":")[0]), x.split(":")[1]) for x in a.configs.split(",")]
        confs = [(int(D) if D == int(D) else D, K) for D, K in confs]
    else:
        confs = cf.nodule_configs(a.k_order.split(","))
    depths = cf.DEPTHS
    rows, facts = [], []
    for D, K in confs:
        partial = []

        def on_depth(d, f):
            # large strain: keep the depths reached so far on disk
            partial.append(cf.row("axisym", a.strain, a.h, D, K, 0, d, f))
            cf.write_rows(a.out, rows + partial)

        F, info = curve(a.strain, a.h, D, K, depths, sizes=a.sizes,
                        on_depth=on_depth if a.strain == "large" else None)
        rows += [cf.row("axisym", a.strain, a.h, D, K, 0, d, f) for d, f in zip(depths, F)
                 if np.isfinite(f)]
        facts.append(info)
        print(f"{a.strain} h={a.h:g} D={D} K={K}: {info}", flush=True)
        cf.write_rows(a.out, rows)  # rewrite after each configuration (partial results)
        meta = dict(command=" ".join(["python -m palpate_fe"] + sys.argv[1:]),
                    tool_commit=_commit(), seconds=round(time.time() - t0, 1), runs=facts)
        with open(os.path.splitext(a.out)[0] + ".json", "w") as f:
            json.dump(meta, f, indent=1)
    return 0


def cmd_merge(a):
    n = cf.merge(a.parts, a.out)
    print(f"{a.out}: {n} rows")
    return 0


def cmd_point(a):
    depths = [float(x) for x in a.d.split(",")]
    F, info = curve(a.strain, a.h, a.D, a.K, depths, sizes=a.sizes, verbose=a.verbose)
    for d, f in zip(depths, F):
        print(f"{a.strain} h={a.h:g} D={a.D:g} K={a.K} d={d:g}: {f * 1e-3:.9e} N per kPa")
    print(json.dumps(info))
    return 0


def cmd_ci(a):
    """Quick validation on coarse meshes plus two table points recomputed coarsely."""
    from .validate import Checks, run
    ok = run(quick=True)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    table = os.path.join(here, "tables", "axisym.csv")
    c = Checks()
    print("== committed table against the coarse mesh (small strain, h = 40 mm, d = 3 mm)")
    for D, K in [(0, "1"), (15, "rigid")]:
        ref = cf.lookup(table, model="axisym", strain="small", h_mm=40, diameter_mm=D, K=K,
                        depth_mm=3.0)
        if ref is None:
            print(f"  [FAIL] no row for D={D} K={K} in {table}")
            ok = False
            continue
        F, _ = curve("small", 40, D, K, [3.0], sizes="coarse")
        ok &= c.check(f"coarse D={D} K={K} d=3 mm vs table", F[0] * 1e-3, ref, a.tol)
    n_bad = sum(not r["ok"] for r in c.results)
    print(f"ci table points: {len(c.results) - n_bad} passed, {n_bad} failed")
    return 0 if ok else 1


def main(argv=None):
    np.seterr(all="ignore")
    p = argparse.ArgumentParser(prog="python -m palpate_fe", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate", help="closed-form and refinement checks")
    v.add_argument("--quick", action="store_true", help="coarse meshes, a few points")
    v.add_argument("--only", help="comma list of: halfspace,dimitriadis,width,small,large")
    v.add_argument("--json", help="write the results here")
    v.set_defaults(fn=cmd_validate)
    t = sub.add_parser("table", help="tabulate F(d) for a set of configurations")
    t.add_argument("--strain", choices=["small", "large"], required=True)
    t.add_argument("--h", type=float, required=True)
    t.add_argument("--k-order", default="2.8,rigid,10")
    t.add_argument("--configs", help="comma list of D:K (default: the whole grid)")
    t.add_argument("--sizes", default=None, help="production, large or coarse")
    t.add_argument("--out", required=True)
    t.set_defaults(fn=cmd_table)
    m = sub.add_parser("merge", help="merge part CSVs into one table")
    m.add_argument("--out", required=True)
    m.add_argument("parts", nargs="+")
    m.set_defaults(fn=cmd_merge)
    q = sub.add_parser("point", help="one configuration at some depths")
    q.add_argument("--strain", choices=["small", "large"], default="small")
    q.add_argument("--h", type=float, default=40)
    q.add_argument("--D", type=float, default=0)
    q.add_argument("--K", default="1")
    q.add_argument("--d", default="1,3,6")
    q.add_argument("--sizes", default=None)
    q.add_argument("--verbose", action="store_true")
    q.set_defaults(fn=cmd_point)
    c = sub.add_parser("ci", help="the quick check run by tools/fe/ci.sh")
    c.add_argument("--tol", type=float, default=0.03)
    c.set_defaults(fn=cmd_ci)
    a = p.parse_args(argv)
    return a.fn(a)


if __name__ == "__main__":
    sys.exit(main())
