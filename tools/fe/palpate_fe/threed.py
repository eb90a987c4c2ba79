"""Coarse 3D small-strain model of an off-axis inclusion: python -m palpate_fe.threed ...

A frictionless rigid sphere (R = 4 mm) indents to depth d the top z = 0 of an exactly
incompressible (nu = 0.5) linear-elastic layer of thickness h bonded at z = -h.  A
bonded spherical inclusion (diameter D, top 5 mm below the surface, modulus ratio K)
sits with its centre at lateral offset rho along +x from the indenter axis (x = y = 0).

Discretisation
* Half model by symmetry about the plane y = 0 (u_y = 0 there) on the box
  x in [-W, W], y in [0, W], z in [-h, 0]; bottom u = 0, sides and top traction-free
  (the top except for the contact reactions).
* Mixed u-p formulation, Taylor-Hood P2/P1 tetrahedra (inf-sup stable, so nu = 0.5 does
  not lock): int 2 mu eps(u):eps(v) - int p div v = <f, v>, int q div u = 0, mu = E/3.
  A pressure term -1e-9 int p q (a bulk modulus of 1e9 E_bg: 1/2 - nu < 2e-10) makes the
  matrix symmetric quasi-definite, so SuperLU factorises it in symmetric mode with
  diagonal pivots (about 15 x faster than with partial pivoting, same forces).
* Mesh: a graded tensor-product grid (``mesh.graded``) split into tetrahedra, then
  refined by longest-edge bisection to a target size in the contact zone and in one
  box that holds every inclusion position of the table, so all curves (and the
  no-nodule curve) share a single mesh and the ratios F_D/F_none are taken on the
  same discretisation.  The inclusion is not meshed conformingly: its modulus is
  assigned per quadrature point (stiffness = background + (K - 1) x the inclusion's
  part, the latter integrated with a higher-order rule on the elements it touches).
* Contact: the same surface-compliance / active-set scheme as ``small.SmallStrain``
  (one sparse LU factorisation, unit downward loads at the candidate top nodes r < R,
  then per depth the active-set iteration with the gap u_z <= -(d - (R - sqrt(R^2 -
  r^2))), frictionless).  The force is twice the sum of the half model's reactions.

Forces are per kPa of background Young's modulus (newtons for E_bg = 1 kPa, lengths in
mm), in the CSV format of ``configs``.
"""
import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from skfem import (Basis, BilinearForm, ElementTetP1, ElementTetP2, ElementVector,
                   MeshTet, asm)
from skfem.helpers import ddot, div, sym_grad

from . import configs as cf
from .common import R_SPHERE
from .mesh import NODULE_TOP, graded, nodule_geometry
from .small import SmallStrain

H = 40.0
K_NODULE = "2.8"
DEPTHS = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
OFFSETS = [0, 1, 2, 3, 5, 8]
DIAMETERS = [9, 15, 3]  # computation order (the table is written sorted)
EPS_P = 1.0e-9  # pressure regularisation (1/kPa), see Model3D


@dataclass(frozen=True)
class Sizes3D:
    """Target element sizes (mm, the leg of the cube a tetrahedron came from)."""

    contact: float = 0.75  # r <= 5.2 mm, z >= -1.2 mm
    ring: float = 1.5      # r <= 8 mm, z >= -4 mm (grading into the inclusion box)
    near: float = 2.2      # the inclusion box
    base: float = 3.0      # base grid in the inclusion box
    far: float = 20.0
    growth: float = 1.8

    def scaled(self, s):
        return replace(self, contact=self.contact * s, ring=self.ring * s, near=self.near * s,
                       base=self.base * s)


def inclusion_box(diameters=DIAMETERS, offsets=OFFSETS):
    """(x0, x1, ymax, zmin, zmax) enclosing every inclusion of the table, plus a margin."""
    rmax = max(diameters) / 2.0
    m = 1.0
    return (min(offsets) - rmax - m, max(offsets) + rmax + m, rmax + m,
            -(NODULE_TOP + max(diameters)) - m, -NODULE_TOP + m)


def _target(x, s: Sizes3D, box, extra=()):
    X, Y, Z = x
    t = np.full(X.shape, np.inf)
    for (x0, x1, ym, zmin, zmax), size in [(box, s.near)] + list(extra):
        inb = (X >= x0) & (X <= x1) & (Y <= ym) & (Z >= zmin) & (Z <= zmax)
        t[inb] = np.minimum(t[inb], size)
    r = np.hypot(X, Y)
    ring = (r <= 8.0) & (Z >= -4.0)
    t[ring] = np.minimum(t[ring], s.ring)
    con = (r <= 5.2) & (Z >= -1.2)
    t[con] = np.minimum(t[con], s.contact)
    return t


def build_mesh3d(h=H, W=60.0, sizes: Sizes3D = Sizes3D(), box=None, max_passes=20,
                 extra=()):
    """The graded, bisection-refined half-model MeshTet (y >= 0).

    ``extra``: further (box, size) pairs refined to that size (a local refinement).
    """
    if box is None:
        box = inclusion_box()
    x0, x1, ym, zmin, _ = box
    s = sizes
    xp = graded(W, max(x1, 8.0), s.base, s.growth, s.far)
    xn = graded(W, max(-x0, 8.0), s.base, s.growth, s.far)
    xs = np.concatenate([-xn[::-1], xp[1:]])
    ys = graded(W, max(ym, 8.0), s.base, s.growth, s.far)
    zs = -graded(h, min(h, -zmin), s.base, s.growth, s.far)[::-1]
    m = MeshTet.init_tensor(xs, ys, zs)
    for _ in range(max_passes):
        p, t = m.p, m.t
        pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
        size = np.max([np.linalg.norm(p[:, t[i]] - p[:, t[j]], axis=0) for i, j in pairs],
                      axis=0)
        tgt = np.min([_target(p[:, t[i]], s, box, extra) for i in range(4)]
                     + [_target(p[:, t].mean(axis=1), s, box, extra)], axis=0)
        # a cube of leg a splits into tetrahedra with longest edge a sqrt(3)
        mark = np.nonzero(size > 1.05 * tgt * np.sqrt(3.0))[0]
        if mark.size == 0:
            break
        m = m.refined(mark)
    return m


@BilinearForm
def _a(u, v, w):
    return 2.0 * w.mu * ddot(sym_grad(u), sym_grad(v))


@BilinearForm
def _b(u, q, w):
    return -q * div(u)


@BilinearForm
def _mass(p, q, w):
    return p * q


class Layer3D:
    """Bases, assembled background blocks and boundary dofs of one half-model mesh."""

    def __init__(self, mesh, h=H, E=1.0, intorder_incl=4):
        t0 = time.time()
        self.mesh = mesh
        self.h = h
        self.mu0 = E / 3.0
        self.intorder_incl = intorder_incl
        self.ub = Basis(mesh, ElementVector(ElementTetP2()), intorder=2)
        self.pb = Basis(mesh, ElementTetP1(), intorder=2)
        self.nu, self.np = self.ub.N, self.pb.N
        self.A0 = asm(_a, self.ub, mu=self.mu0)
        self.B = asm(_b, self.ub, self.pb)
        self.Mp = asm(_mass, self.pb)
        tol = 1e-9
        bottom = self.ub.get_dofs(lambda x: x[2] < -h + tol).all()
        sym = self.ub.get_dofs(lambda x: x[1] < tol).all("u^2")
        fixed = np.union1d(bottom, sym)
        free_u = np.setdiff1d(np.arange(self.nu), fixed)
        self.free = np.concatenate([free_u, self.nu + np.arange(self.np)])
        top = self.ub.get_dofs(lambda x: x[2] > -tol)
        tz = top.all("u^3")
        locs = self.ub.doflocs[:, tz]
        r = np.hypot(locs[0], locs[1])
        order = np.argsort(r)
        self.top_z, self.top_r = tz[order], r[order]
        self.setup_seconds = time.time() - t0

    def inclusion_part(self, D, offset, K):
        """(K - 1) x stiffness of the inclusion ball, integrated per quadrature point."""
        zc, rad = nodule_geometry(D)
        c = np.array([offset, 0.0, zc])
        p, t = self.mesh.p, self.mesh.t
        # elements whose bounding sphere (centroid, max vertex distance) meets the ball
        cen = p[:, t].mean(axis=1)
        ext = np.max([np.linalg.norm(p[:, t[i]] - cen, axis=0) for i in range(4)], axis=0)
        near = np.nonzero(np.linalg.norm(cen - c[:, None], axis=0) < rad + ext)[0]
        sub = Basis(self.mesh, ElementVector(ElementTetP2()), elements=near,
                    intorder=self.intorder_incl)

        @BilinearForm
        def a_in(u, v, w):
            x = w.x
            inside = ((x[0] - c[0]) ** 2 + x[1] ** 2 + (x[2] - c[2]) ** 2) < rad ** 2
            return 2.0 * self.mu0 * (K - 1.0) * inside * ddot(sym_grad(u), sym_grad(v))

        return asm(a_in, sub), int(near.size)


class Model3D(SmallStrain):
    """One configuration on a Layer3D: factorisation, surface compliance and F(d).

    ``solve`` (the active-set iteration) and ``gap_target`` are those of SmallStrain;
    the reactions are the half model's, so ``force`` doubles their sum.
    """

    def __init__(self, layer: Layer3D, D=0.0, offset=0.0, K=1.0, R=R_SPHERE,
                 permc_spec="MMD_AT_PLUS_A", eps=EPS_P, pivot=False):
        t0 = time.time()
        L = layer
        self.R = R
        self.layer = L
        A = L.A0
        self.incl_elements = 0
        if D > 0 and K != 1.0:
            Ai, self.incl_elements = L.inclusion_part(D, offset, K)
            A = A + Ai
        # -eps Mp makes the matrix symmetric quasi-definite, so that it factorises stably
        # with diagonal pivots in SuperLU's symmetric mode (no pivoting fill); it is a
        # bulk modulus of 1/eps = 1e9 E, i.e. nu = 0.5 to within 2e-10.
        M = sp.bmat([[A, L.B.T], [L.B, -eps * L.Mp]], format="csc")
        Mff = M[L.free][:, L.free].tocsc()
        if pivot:
            lu = splu(Mff, permc_spec=permc_spec)
        else:
            lu = splu(Mff, permc_spec=permc_spec, diag_pivot_thresh=0.0,
                      options=dict(SymmetricMode=True))
        self.lu_nnz = int(lu.L.nnz + lu.U.nnz)
        self.factor_seconds = time.time() - t0
        cand = L.top_r < R * (1 - 1e-9)
        self.cand_r = L.top_r[cand]
        dofs = L.top_z[cand]
        pos = np.searchsorted(L.free, dofs)
        assert np.all(L.free[pos] == dofs)
        m = dofs.size
        C = np.empty((m, m))
        chunk = 64
        for s in range(0, m, chunk):
            cols = np.arange(s, min(m, s + chunk))
            rhs = np.zeros((L.free.size, cols.size))
            rhs[pos[cols], np.arange(cols.size)] = -1.0  # unit downward loads
            X = lu.solve(rhs)
            C[:, cols] = -X[pos, :]
        self.asym = float(np.abs(C - C.T).max() / np.abs(C).max())
        self.C = 0.5 * (C + C.T)
        self.ndofs = int(L.free.size)
        self.nelem = int(L.mesh.t.shape[1])
        self.seconds = time.time() - t0

    def force(self, d):
        """Indentation force (mN for E in kPa) at depth d, full model."""
        return 2.0 * float(self.solve(d).sum())


def mesh_facts(layer):
    return dict(elements=int(layer.mesh.t.shape[1]), vertices=int(layer.mesh.p.shape[1]),
                u_dofs=int(layer.nu), p_dofs=int(layer.np), free_dofs=int(layer.free.size),
                contact_candidates=int(np.sum(layer.top_r < R_SPHERE * (1 - 1e-9))))


def axisym_small(path, D, K, depths):
    out = []
    for d in depths:
        out.append(cf.lookup(path, model="axisym", strain="small", h_mm=40, diameter_mm=D,
                             K=K, depth_mm=d))
    return np.array([np.nan if v is None else v * 1e3 for v in out])


def _commit(path):
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "log", "-1", "--format=%h", "--", path], cwd=here,
                             capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", path], cwd=here,
                               capture_output=True, text=True).stdout.strip()
        return (out or "uncommitted") + (" (modified)" if dirty else "")
    except OSError:
        return "unknown"


def _run_config(layer, D, rho, K, depths, log):
    k = float(K)
    m = Model3D(layer, D, rho, k)
    F = m.forces(depths)
    info = dict(D=D, offset=rho, K=K, seconds=round(m.seconds, 1),
                factor_seconds=round(m.factor_seconds, 1),
                inclusion_elements=m.incl_elements, lu_nnz=m.lu_nnz,
                compliance_asymmetry=m.asym)
    log(f"  D={D} rho={rho} K={K}: {info}")
    return F, info


def cmd_run(a):
    t0 = time.time()
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    axi = os.path.join(here, "tables", "axisym.csv")
    out = a.out
    meta_path = os.path.splitext(out)[0] + ".json"
    depths = DEPTHS
    diameters = [int(x) for x in a.diameters.split(",")] if a.diameters else DIAMETERS
    offsets = [float(x) for x in a.offsets.split(",")] if a.offsets else OFFSETS
    offsets = [int(o) if o == int(o) else o for o in offsets]
    log = lambda s: print(s, flush=True)
    sizes = Sizes3D().scaled(a.scale)
    box = inclusion_box()
    mesh = build_mesh3d(H, a.W, sizes, box)
    layer = Layer3D(mesh, H)
    mf = mesh_facts(layer)
    log(f"mesh: {mf}, W={a.W}, sizes={asdict(sizes)}, setup {layer.setup_seconds:.1f} s")
    meta = dict(command=" ".join(["python -m palpate_fe.threed"] + sys.argv[1:]),
                module="tools/fe/palpate_fe/threed.py", module_commit=_commit(__file__),
                date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                model=("half model (u_y = 0 on y = 0), box x in [-W, W], y in [0, W], "
                       "z in [-40, 0] mm, bottom bonded, sides traction-free; Taylor-Hood "
                       "P2/P1 tetrahedra, nu = 0.5 (pressure regularisation -1e-9 int p q, "
                       "1/2 - nu < 2e-10); inclusion modulus per quadrature "
                       f"point (order-{layer.intorder_incl} rule on the elements it touches); "
                       "frictionless active-set contact on the top P2 nodes with r < R; force "
                       "= 2 x the sum of the reactions"),
                W_mm=a.W, sizes_mm=asdict(sizes), inclusion_box_mm=list(box), mesh=mf,
                solver=dict(factorisation="scipy.sparse.linalg.splu (SuperLU)",
                            permc_spec="MMD_AT_PLUS_A", symmetric_mode=True,
                            diag_pivot_thresh=0.0, pressure_regularisation=EPS_P,
                            threads="OMP_NUM_THREADS=1",
                            contact=("surface compliance from unit loads at the candidate "
                                     "nodes, active-set iteration per depth "
                                     "(small.SmallStrain.solve), tolerance 1e-12 x max(1, d)")),
                runs=[], checks={})
    rows = {}

    def flush():
        keyed = sorted(rows.values(), key=lambda x: (float(x[3]), float(x[5]), float(x[6])))
        cf.write_rows(out, keyed)
        meta["seconds"] = round(time.time() - t0, 1)
        with open(meta_path, "w") as f:
            json.dump(meta, f, indent=1)

    def add(D, K, rho, F):
        for d, f in zip(depths, F):
            r = cf.row("3d", "small", H, D, K, rho, d, f)
            rows[(D, rho, d)] = r

    F0, info = _run_config(layer, 0, 0, "1", depths, log)
    meta["runs"].append(info)
    add(0, "1", 0, F0)
    ref0 = axisym_small(axi, 0, "1", depths)
    err0 = F0 / ref0 - 1.0
    meta["checks"]["no_nodule_vs_axisym"] = [
        dict(depth_mm=d, force_3d_n=f * 1e-3, force_axisym_n=r * 1e-3, rel_error=e)
        for d, f, r, e in zip(depths, F0, ref0, err0)]
    log("check: 3D no-nodule vs axisymmetric small strain h = 40: "
        + ", ".join(f"d={d:g}: {100 * e:+.2f} %" for d, e in zip(depths, err0)))
    flush()
    meta["checks"]["rho0_excess_vs_axisym"] = {}
    for D in diameters:
        for rho in offsets:
            F, info = _run_config(layer, D, rho, K_NODULE, depths, log)
            meta["runs"].append(info)
            add(D, K_NODULE, rho, F)
            ratio = F / F0
            log(f"  ratios D={D} rho={rho}: "
                + ", ".join(f"d={d:g}: {q:.5f}" for d, q in zip(depths, ratio)))
            if rho == 0:
                refD = axisym_small(axi, D, K_NODULE, depths)
                ra = refD / ref0
                meta["checks"]["rho0_excess_vs_axisym"][str(D)] = [
                    dict(depth_mm=d, ratio_3d=q, ratio_axisym=r, excess_difference=q - r,
                         excess_rel_error=(q - 1) / (r - 1) - 1)
                    for d, q, r in zip(depths, ratio, ra)]
                log(f"check: D={D} rho=0 excess F_D/F_none - 1, 3D minus axisym: "
                    + ", ".join(f"d={d:g}: {q - 1:.5f} vs {r - 1:.5f} ({q - r:+.5f})"
                                for d, q, r in zip(depths, ratio, ra)))
            flush()
    log(f"done in {time.time() - t0:.0f} s")
    return 0


def _table_ratio(path, D, rho, depths):
    """F_D/F_none at the given depths from a 3D table (None where a row is missing)."""
    out = []
    for d in depths:
        f0 = cf.lookup(path, model="3d", diameter_mm=0, depth_mm=d)
        f = cf.lookup(path, model="3d", diameter_mm=D, offset_mm=rho, depth_mm=d)
        out.append(None if f0 is None or f is None else f / f0)
    return out


def cmd_check(a):
    """F_D/F_none for one case on other meshes (finer or wider) against a first one.

    ``--meshes scale:W,...``; with ``--table`` the first mesh's ratios are read from that
    table (made on the default mesh, scale 1 and W = 60 mm; read after the other meshes
    are done) instead of recomputed.
    """
    t0 = time.time()
    depths = [float(x) for x in a.d.split(",")]
    log = lambda s: print(s, flush=True)
    res = dict(command=" ".join(["python -m palpate_fe.threed"] + sys.argv[1:]),
               module_commit=_commit(__file__), D=a.D, offset=a.offset, K=K_NODULE,
               depths_mm=depths, meshes=[])
    ratios = []
    for spec in a.meshes.split(","):
        scale, W = (float(x) for x in spec.split(":"))
        sizes = Sizes3D().scaled(scale)
        extra = []
        if a.local is not None:
            # refine the ring under the contact and a box around this inclusion only
            sizes = replace(sizes, ring=sizes.ring * a.local)
            extra = [(inclusion_box([a.D], [a.offset]), Sizes3D().near * a.local)]
        layer = Layer3D(build_mesh3d(H, W, sizes, extra=extra), H)
        mf = mesh_facts(layer)
        log(f"mesh scale={scale} W={W} local={a.local} extra={extra}: {mf}")
        F0, i0 = _run_config(layer, 0, 0, "1", depths, log)
        F, i1 = _run_config(layer, a.D, a.offset, K_NODULE, depths, log)
        ratios.append(F / F0)
        res["meshes"].append(dict(scale=scale, W_mm=W, sizes_mm=asdict(sizes),
                                  local_refinement=a.local, extra_boxes=extra, mesh=mf,
                                  force_none_n=list(F0 * 1e-3), force_n=list(F * 1e-3),
                                  ratio=list(F / F0), runs=[i0, i1]))
        log("  ratio: " + ", ".join(f"d={d:g}: {q:.5f}" for d, q in zip(depths, F / F0)))
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    if a.table:  # read at the end: the table may still be being written during the run
        q = _table_ratio(a.table, a.D, a.offset, depths)
        ratios.insert(0, np.array(q, dtype=float))
        res["meshes"].insert(0, dict(scale=1.0, W_mm=60.0, source=a.table, ratio=q))
        log(f"table {a.table}: ratio " + ", ".join(f"d={d:g}: {x:.5f}" for d, x in zip(depths, q)))
    res["ratio_change"] = [list(r - ratios[0]) for r in ratios[1:]]
    res["excess_rel_change"] = [list((r - 1) / (ratios[0] - 1) - 1) for r in ratios[1:]]
    res["seconds"] = round(time.time() - t0, 1)
    for r in ratios[1:]:
        log("change in F_D/F_none against the first mesh: "
            + ", ".join(f"d={d:g}: {c:+.5f} (excess {100 * ((q - 1) / (q0 - 1) - 1):+.1f} %)"
                        for d, c, q, q0 in zip(depths, r - ratios[0], r, ratios[0])))
    with open(a.json, "w") as f:
        json.dump(res, f, indent=1)
    return 0


def cmd_mesh(a):
    sizes = Sizes3D().scaled(a.scale)
    t0 = time.time()
    layer = Layer3D(build_mesh3d(H, a.W, sizes), H)
    print(mesh_facts(layer), f"{time.time() - t0:.1f} s")
    return 0


def cmd_merge_checks(a):
    """Put check JSON files (from ``check``) into the table's provenance JSON."""
    with open(a.meta) as f:
        meta = json.load(f)
    for name, path in zip(a.names.split(","), a.checks):
        with open(path) as f:
            meta["checks"][name] = json.load(f)
    with open(a.meta, "w") as f:
        json.dump(meta, f, indent=1)
    return 0


def main(argv=None):
    np.seterr(all="ignore")
    p = argparse.ArgumentParser(prog="python -m palpate_fe.threed", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="the off-axis table (and its JSON beside it)")
    r.add_argument("--out", required=True)
    r.add_argument("--diameters", help="comma list (default 9,15,3)")
    r.add_argument("--offsets", help="comma list (default 0,1,2,3,5,8)")
    r.add_argument("--scale", type=float, default=1.0)
    r.add_argument("--W", type=float, default=60.0)
    r.set_defaults(fn=cmd_run)
    c = sub.add_parser("check", help="one case on the base mesh and on a finer or wider one")
    c.add_argument("--D", type=float, default=9)
    c.add_argument("--offset", type=float, default=2)
    c.add_argument("--d", default="1,5")
    c.add_argument("--meshes", default="0.8:60", help="comma list of scale:W")
    c.add_argument("--table", help="take the first mesh's ratios from this 3D table")
    c.add_argument("--local", type=float, help=("instead of scaling everything, multiply "
                                                "the ring size and the size in a box "
                                                "around this inclusion by this factor"))
    c.add_argument("--json", required=True)
    c.set_defaults(fn=cmd_check)
    m = sub.add_parser("mesh", help="mesh facts only")
    m.add_argument("--scale", type=float, default=1.0)
    m.add_argument("--W", type=float, default=60.0)
    m.set_defaults(fn=cmd_mesh)
    g = sub.add_parser("merge-checks", help="add check JSONs to the table's JSON")
    g.add_argument("--meta", required=True)
    g.add_argument("--names", required=True)
    g.add_argument("checks", nargs="+")
    g.set_defaults(fn=cmd_merge_checks)
    a = p.parse_args(argv)
    return a.fn(a)


if __name__ == "__main__":
    sys.exit(main())
