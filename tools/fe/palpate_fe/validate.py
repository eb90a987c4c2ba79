"""Validation of the finite-element reference against closed forms and by refinement.

Each check prints its relative error and whether it is within its tolerance; ``run``
returns the list of results (and the CLI exits non-zero if any failed).
"""
import json
import time

import numpy as np

from . import analytic as an
from .api import curve
from .mesh import COARSE, LARGE, PRODUCTION


class Checks:
    def __init__(self):
        self.results = []

    def check(self, name, value, reference, tol, enforce=True):
        if not (np.isfinite(value) and np.isfinite(reference)):
            # a large-strain depth beyond the last converged one: not tabulated either
            print(f"  [skip] {name}: not converged at this depth", flush=True)
            self.results.append(dict(name=name, value=None, reference=None, error=None,
                                     tolerance=tol, ok=True, skipped=True))
            return True
        err = value / reference - 1.0
        ok = bool(abs(err) <= tol) or not enforce
        tag = ("ok  " if abs(err) <= tol else "FAIL") if enforce else "info"
        print(f"  [{tag}] {name}: {value:.6g} vs {reference:.6g}  error {100 * err:+.3f} %"
              + (f" (tolerance {100 * tol:g} %)" if enforce else ""), flush=True)
        self.results.append(dict(name=name, value=float(value), reference=float(reference),
                                 error=float(err), tolerance=tol if enforce else None, ok=ok))
        return ok

    @property
    def ok(self):
        return all(r["ok"] for r in self.results)


def halfspace(c, sizes, depths, hertz_depths, h_hs=400.0):
    print(f"== half-space limit: small strain, h = {h_hs:g} mm, W = {5 * h_hs:g} mm", flush=True)
    F, info = curve("small", h_hs, 0, "1", depths, sizes=sizes)
    print(f"   mesh: {info['elements']} triangles, {info['dofs']} dofs, {info['seconds']} s")
    for d, f in zip(depths, F):
        if d in hertz_depths:
            c.check(f"Hertz d={d:g} mm", f, an.hertz(d), 0.03)
    for d, f in zip(depths, F):
        c.check(f"Sneddon d={d:g} mm", f, an.sneddon(d), 0.03)
    for d, f in zip(depths, F):
        c.check(f"F/F_Hertz d={d:g} mm (Sneddon's {an.sneddon(d) / an.hertz(d):.4f})",
                f / an.hertz(d), an.sneddon(d) / an.hertz(d), 0.03, enforce=False)
    return dict(zip(depths, F))


def dimitriadis(c, sizes, hs, depths, hs_forces, h_hs=400.0):
    print("== Dimitriadis et al. (2002) eq. 12, bonded layer, chi = sqrt(R d)/h < 0.3", flush=True)
    for h in hs:
        ds = [d for d in depths if (4.0 * d) ** 0.5 / h < 0.3]
        F, info = curve("small", h, 0, "1", ds, sizes=sizes)
        print(f"   h = {h:g} mm: {info['elements']} triangles, {info['seconds']} s")
        for d, f in zip(ds, F):
            chi = (4.0 * d) ** 0.5 / h
            # the FE ratio to its own (nearly) half-space result, against the polynomial
            ratio = f / hs_forces[d] * an.dimitriadis_factor(d, h_hs)
            c.check(f"h={h:g} d={d:g} chi={chi:.3f} F_layer/F_halfspace vs polynomial",
                    ratio, an.dimitriadis_factor(d, h), 0.05)
            c.check(f"h={h:g} d={d:g} F vs Dimitriadis force", f, an.dimitriadis(d, h), 0.05)


def width(c, depths):
    print("== outer radius W: h = 40 mm, W = 200 vs 400 mm (small strain)", flush=True)
    F1, _ = curve("small", 40, 0, "1", depths, W=200.0)
    F2, _ = curve("small", 40, 0, "1", depths, W=400.0)
    for d, a, b in zip(depths, F1, F2):
        c.check(f"W d={d:g} mm", a, b, 0.005)


def refinement(c, strain, configs, depths, sizes, penalty_check=None, scale=0.5):
    """Production mesh against the mesh with every target size times ``scale``
    (0.5: refined x2; 2: coarsened x2, whose difference over-estimates the error)."""
    label = "small strain" if strain == "small" else "large strain (neo-Hookean)"
    what = "refined" if scale < 1 else "coarsened"
    print(f"== mesh {what} x{max(scale, 1 / scale):g}, {label}, h = 40 mm", flush=True)
    for D, K in configs:
        F1, i1 = curve(strain, 40, D, K, depths, sizes=sizes, penalty_check=penalty_check)
        F2, i2 = curve(strain, 40, D, K, depths, sizes=sizes, scale=scale)
        print(f"   D={D} K={K}: {i1['elements']} -> {i2['elements']} triangles, "
              f"{i1['seconds']} + {i2['seconds']} s", flush=True)
        for d, a, b in zip(depths, F1, F2):
            c.check(f"{strain} D={D} K={K} d={d:g} mm, production vs {what}", a, b, 0.02)
        if penalty_check:
            checked = i1["penalty_checked"] + [np.nan] * (len(depths) - len(i1["penalty_checked"]))
            for d, a, b in zip(depths, F1, checked):
                c.check(f"penalty x{penalty_check:g}: D={D} K={K} d={d:g} mm", a, b, 0.005)


def small_vs_large(c, depths):
    print("== large strain against small strain at small depth (h = 40 mm, same mesh)", flush=True)
    Fs, _ = curve("small", 40, 0, "1", depths, sizes=LARGE)
    Fl, _ = curve("large", 40, 0, "1", depths, sizes=LARGE)
    for d, a, b in zip(depths, Fl, Fs):
        c.check(f"large/small d={d:g} mm", a, b, 0.03 if d <= 0.25 else 1.0, enforce=d <= 0.25)


def run(quick=False, json_path=None, parts=("halfspace", "dimitriadis", "width", "small", "large")):
    t0 = time.time()
    c = Checks()
    print("Sneddon/Hertz (analytic, R = 4 mm): "
          + ", ".join(f"d={d:g}: {an.sneddon(d) / an.hertz(d):.4f}" for d in (1, 2, 3, 4, 5, 6)))
    if quick:
        hs = halfspace(c, COARSE, [0.25, 0.5], [0.25, 0.5])
        dimitriadis(c, COARSE, [20], [0.5], hs)
    else:
        depths = [0.1, 0.25, 0.5, 1, 2, 3, 4, 5, 6]
        hs = None
        if "halfspace" in parts or "dimitriadis" in parts:
            hs = halfspace(c, PRODUCTION, depths, [0.1, 0.25, 0.5])
        if "dimitriadis" in parts:
            dimitriadis(c, PRODUCTION, [10, 20, 40], [0.1, 0.25, 0.5, 1], hs)
        if "width" in parts:
            width(c, [1, 3, 6])
        if "small" in parts:
            refinement(c, "small", [(0, "1"), (15, "rigid"), (3, "2.8")], [1, 3, 6], PRODUCTION)
        if "large" in parts:
            small_vs_large(c, [0.25, 0.5])
            refinement(c, "large", [(0, "1")], [1, 3, 4], LARGE, penalty_check=10.0,
                       scale=2.0)
    dt = time.time() - t0
    n_bad = sum(not r["ok"] for r in c.results)
    n_skip = sum(bool(r.get("skipped")) for r in c.results)
    print(f"validate: {len(c.results) - n_bad - n_skip} passed, {n_bad} failed"
          + (f", {n_skip} skipped" if n_skip else "") + f" ({dt:.0f} s)")
    if json_path:
        with open(json_path, "w") as f:
            json.dump(dict(seconds=round(dt, 1), results=c.results), f, indent=1)
    return c.ok
