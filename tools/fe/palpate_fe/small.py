"""Small-strain, exactly incompressible (nu = 0.5) axisymmetric indentation.

Mixed u-p formulation with Taylor-Hood P2/P1 triangles (inf-sup stable, so nu = 0.5
does not lock): find (u, p) with

    int 2 mu eps(u):eps(v) 2 pi r - int p div(v) 2 pi r = <f, v>
    int q div(u) 2 pi r = 0

where eps has the axisymmetric components rr, zz, rz and the hoop strain u_r/r and
div u = du_r/dr + u_r/r + du_z/dz; mu = E/3.  Bottom bonded (u = 0), axis u_r = 0,
outer edge and top traction-free except for the contact reactions.

Frictionless contact with the rigid sphere (radius R, lowest point at depth d), in the
small-strain setting: each top-surface node at radius r_i < R must stay below the
sphere, u_z,i <= -(d - (R - sqrt(R^2 - r_i^2))), with only vertical (frictionless)
reactions p_i >= 0.  Because the problem is linear, the surface compliance matrix C
(u_z at the candidate nodes under unit downward nodal loads there; one factorisation
and one multi-right-hand-side solve) gives the same discrete problem exactly, and each
depth is then a small linear complementarity problem solved by an active-set
iteration: constrain the penetrating nodes, release those with tensile reaction,
repeat until stable.  The force is the sum of the nodal reactions (the assembly carries
the 2 pi r weight, so a nodal load is the total force on its ring).
"""
import time

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import nnls
from scipy.sparse.linalg import splu
from skfem import BilinearForm, asm

from .common import R_SPHERE, TWO_PI, Layer, modulus_field


def _forms(D, K, E=1.0):
    mu0 = E / 3.0

    @BilinearForm
    def a(u, v, w):
        r = w.x[0]
        mu = mu0 * modulus_field(w.x, D, K)
        gu, gv = u.grad, v.grad
        e = (gu[0, 0] * gv[0, 0] + gu[1, 1] * gv[1, 1]
             + 0.5 * (gu[0, 1] + gu[1, 0]) * (gv[0, 1] + gv[1, 0])
             + u.value[0] * v.value[0] / r ** 2)
        return 2.0 * mu * e * TWO_PI * r

    @BilinearForm
    def b(u, q, w):
        r = w.x[0]
        div = u.grad[0, 0] + u.grad[1, 1] + u.value[0] / r
        return -q * div * TWO_PI * r

    return a, b


class SmallStrain:
    """Assembles and factorises one configuration; ``forces`` gives F(d) for many d."""

    def __init__(self, mesh, h, D=0.0, K=1.0, R=R_SPHERE, E=1.0):
        t0 = time.time()
        self.R = R
        L = Layer(mesh, h)
        self.layer = L
        a, b = _forms(D, K, E)
        A = asm(a, L.ub)
        B = asm(b, L.ub, L.pb)
        M = sp.bmat([[A, B.T], [B, None]], format="csc")
        Mff = M[L.free][:, L.free].tocsc()
        lu = splu(Mff, permc_spec="COLAMD")
        cand = L.top_x < R * (1 - 1e-9)
        self.cand_r = L.top_x[cand]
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
        self.C = 0.5 * (C + C.T)
        self.ndofs = L.free.size
        self.nelem = mesh.t.shape[1]
        self.setup_seconds = time.time() - t0

    def gap_target(self, d):
        """Downward displacement the sphere imposes at each candidate node."""
        r = self.cand_r
        return d - (self.R - np.sqrt(self.R ** 2 - r ** 2))

    def solve(self, d, max_iter=500):
        """Nodal reactions p >= 0 (mN) at depth d, by an active-set iteration."""
        C = self.C
        delta = self.gap_target(d)
        active = delta > 0
        tol = 1e-12 * max(1.0, d)
        for _ in range(max_iter):
            p = np.zeros_like(delta)
            idx = np.nonzero(active)[0]
            if idx.size:
                p[idx] = cho_solve(cho_factor(C[np.ix_(idx, idx)]), delta[idx])
            neg = p < -tol
            if neg.any():
                active &= ~neg  # release nodes with tensile reaction
                continue
            pen = (C @ p - delta) < -tol  # downward displacement short of the sphere
            pen &= ~active
            if pen.any():
                active |= pen  # constrain nodes that penetrate
                continue
            return np.maximum(p, 0.0)
        # fall back to a non-negative least-squares solution of the same problem
        Lc = np.linalg.cholesky(C)
        p, _ = nnls(Lc.T, np.linalg.solve(Lc, delta))
        return p

    def force(self, d):
        """Indentation force (mN for E in kPa) at depth d."""
        return float(self.solve(d).sum())

    def contact_radius(self, d):
        p = self.solve(d)
        act = np.nonzero(p > 0)[0]
        return float(self.cand_r[act].max()) if act.size else 0.0

    def forces(self, depths):
        return np.array([self.force(d) for d in depths])
