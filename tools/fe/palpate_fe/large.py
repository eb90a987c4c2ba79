"""Large-strain, incompressible neo-Hookean axisymmetric indentation.

Total Lagrangian, mixed u-p with Taylor-Hood P2/P1 triangles.  The stored energy is

    Pi(u, p) = int [ mu/2 (I1 - 3) - mu ln J + p (J - 1) ] 2 pi R dR dZ

(exactly incompressible: p is the Lagrange multiplier of J = 1, so the - mu ln J term
only shifts the pressure; at J = 1 this is the incompressible neo-Hookean solid with
initial shear modulus mu, Young's modulus E = 3 mu).  Axisymmetric deformation
gradient F = [[1 + du_r/dR, du_r/dZ, 0], [du_z/dR, 1 + du_z/dZ, 0], [0, 0, 1 + u_r/R]].
First Piola stress P = mu (F - F^-T) + p J F^-T, consistent tangent

    dP = mu dF + (mu - p J) F^-T dF^T F^-T + p J (F^-T : dF) F^-T + dp J F^-T.

Frictionless contact with the rigid sphere in the deformed configuration: the sphere
(radius R, centre at z = R - d, lowest point at depth d) acts on each top-surface node
through the penalty energy eps/2 w_i <-g_i>^2, g_i = |x_i - c| - R, w_i = int phi_i
2 pi R dS (the node's share of the undeformed surface), so the contact pressure is
eps <-g>.  The indenter is the whole sphere (no shaft).  Newton's method with
backtracking on the residual norm and load steps in d (default 0.25 mm, halved on
failure); the force is the vertical sum of the penalty forces.
"""
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from skfem import FacetBasis, LinearForm, asm

from .common import R_SPHERE, TWO_PI, Layer, modulus_field


def _components(basis, r):
    """B[e, q, a, i]: component a in (dF11, dF12, dF21, dF22, dF33) of local dof i."""
    cols = []
    for phi in basis.basis:
        f = phi[0]
        cols.append(np.stack([f.grad[0, 0], f.grad[0, 1], f.grad[1, 0], f.grad[1, 1],
                              f.value[0] / r]))
    return np.ascontiguousarray(np.stack(cols, axis=-1).transpose(1, 2, 0, 3))


class LargeStrain:
    """Neo-Hookean layer with a penalty-contact sphere; ``run`` steps the depth."""

    def __init__(self, mesh, h, D=0.0, K=1.0, R=R_SPHERE, E=1.0, penalty=1.0e3,
                 contact_reach=3.0, curvature=0.0):
        self.curvature = curvature  # 1: full contact tangent, 0: its normal part only (default)
        self.R = R
        self.penalty = penalty * E  # contact stiffness per area (kPa/mm for E in kPa)
        L = Layer(mesh, h)
        self.layer = L
        r = L.ub.global_coordinates().value[0]
        self.wq = TWO_PI * r * L.ub.dx  # quadrature weights with the 2 pi r factor
        self.B = _components(L.ub, r)   # (ne, nq, 5, 12)
        self.Np = np.stack([phi[0].value for phi in L.pb.basis], axis=-1)  # (ne, nq, 3)
        self.edu = L.ub.element_dofs     # (12, ne)
        self.edp = L.pb.element_dofs     # (3, ne)
        self.mu = (E / 3.0) * modulus_field(L.ub.global_coordinates().value, D, K)
        top = mesh.facets_satisfying(lambda x: x[1] > -1e-9)
        fb = FacetBasis(mesh, L.ub.elem, facets=top)
        wz = asm(LinearForm(lambda v, w: v.value[1] * TWO_PI * w.x[0]), fb)
        sel = L.top_x < R + contact_reach
        self.cr, self.cz = L.top_r[sel], L.top_z[sel]
        self.cX = L.top_x[sel]
        self.cw = wz[self.cz]
        self.U = np.zeros(L.nu + L.np)
        self.ndofs = L.free.size
        self.nelem = mesh.t.shape[1]
        self.newton_iters = 0
        self.stalled = 0
        self.worst_residual = 0.0
        self.verbose = False
        # None: the penalty acts on every node with g < 0 (the default, used for the
        # tables); a boolean array: a fixed active set (``solve_depth_active_set``)
        self.active = None

    # -- assembly --------------------------------------------------------------
    def _fields(self, U):
        """Kinematics at the quadrature points for the displacement-pressure state U."""
        L = self.layer
        u = L.ub.interpolate(U[:L.nu])
        p = L.pb.interpolate(U[L.nu:]).value
        r = L.ub.global_coordinates().value[0]
        gu = u.grad
        F = np.array([[1.0 + gu[0, 0], gu[0, 1]], [gu[1, 0], 1.0 + gu[1, 1]]])
        F33 = 1.0 + u.value[0] / r
        j2 = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
        G = np.array([[F[1, 1], -F[1, 0]], [-F[0, 1], F[0, 0]]]) / j2
        J = j2 * F33
        pJ = p * J
        # tangent dP_a = sum_b C_ab dF_b over the components (11, 12, 21, 22, 33):
        # mu dF + (mu - pJ) F^-T dF^T F^-T + pJ (F^-T : dF) F^-T
        mu = self.mu
        g = [G[0, 0], G[0, 1], G[1, 0], G[1, 1], 1.0 / F33]
        ij = [(0, 0), (0, 1), (1, 0), (1, 1)]
        C = [[None] * 5 for _ in range(5)]
        for a in range(5):
            for b in range(5):
                c = pJ * g[a] * g[b]
                if a == b:
                    c = c + mu
                if a < 4 and b < 4:
                    i, j = ij[a]
                    l, k = ij[b]
                    c = c + (mu - pJ) * G[i, k] * G[l, j]
                elif a == 4 and b == 4:
                    c = c + (mu - pJ) / F33 ** 2
                C[a][b] = c
        return dict(F=F, F33=F33, G=G, J=J, pJ=pJ, mu=mu, C=np.array(C))

    def gaps(self, U, d):
        """Signed gap g_i = |x_i - c| - R of each candidate node to the sphere."""
        yr = self.cX + U[self.cr]
        yz = U[self.cz] - (self.R - d)
        return np.hypot(yr, yz) - self.R

    def _contact(self, U, d, tangent):
        """Penalty contact residual (nu,), optional tangent and force, for the nodes of
        the current active set (springs act on them whatever the sign of the gap; the
        active-set loop in ``solve_depth`` makes the set consistent)."""
        L = self.layer
        x = self.cX + U[self.cr]
        z = U[self.cz]
        cz = self.R - d
        yr, yz = x, z - cz
        dist = np.hypot(yr, yz)
        g = dist - self.R
        act = (g < 0) if self.active is None else self.active
        res = np.zeros(L.nu)
        k = self.penalty * self.cw
        nr, nz = yr / dist, yz / dist
        f = k * g  # gradient of the penalty energy along n (negative when active)
        res[self.cr[act]] += (f * nr)[act]
        res[self.cz[act]] += (f * nz)[act]
        force = float(np.sum((-f * -nz)[act]))
        if not tangent:
            return res, None, force
        a = act
        c = (g / dist)[a] * self.curvature
        kk = k[a]
        n1, n2 = nr[a], nz[a]
        rows = [self.cr[a], self.cr[a], self.cz[a], self.cz[a]]
        cols = [self.cr[a], self.cz[a], self.cr[a], self.cz[a]]
        vals = [kk * (n1 * n1 + c * (1 - n1 * n1)), kk * (n1 * n2 - c * n1 * n2),
                kk * (n2 * n1 - c * n1 * n2), kk * (n2 * n2 + c * (1 - n2 * n2))]
        Kc = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(L.nu, L.nu))
        return res, Kc, force

    def _element_arrays(self, U, tangent):
        fl = self._fields(U)
        wq = self.wq
        mu, pJ, F, F33, G, J = fl["mu"], fl["pJ"], fl["F"], fl["F33"], fl["G"], fl["J"]
        P = mu * (F - G) + pJ * G
        P33 = mu * (F33 - 1.0 / F33) + pJ / F33
        Pv = np.stack([P[0, 0], P[0, 1], P[1, 0], P[1, 1], P33], axis=-1) * wq[..., None]
        ru = np.einsum("eqai,eqa->ei", self.B, Pv)
        rp = np.einsum("eqk,eq->ek", self.Np, (J - 1.0) * wq)
        if not tangent:
            return ru, rp, None, None
        C = np.moveaxis(fl["C"], (0, 1), (2, 3)) * wq[..., None, None]  # (ne, nq, 5, 5)
        CB = C @ self.B
        Kuu = np.einsum("eqai,eqaj->eij", self.B, CB)
        gJ = np.stack([G[0, 0], G[0, 1], G[1, 0], G[1, 1], 1.0 / F33], axis=-1) \
            * (J * wq)[..., None]
        Kup = np.einsum("eqai,eqa,eqk->eik", self.B, gJ, self.Np)
        return ru, rp, Kuu, Kup

    def _scatter_vec(self, ru, rp):
        L = self.layer
        out = np.zeros(L.nu + L.np)
        np.add.at(out, self.edu.T, ru)
        np.add.at(out, L.nu + self.edp.T, rp)
        return out

    def residual(self, U, d):
        ru, rp, _, _ = self._element_arrays(U, False)
        r = self._scatter_vec(ru, rp)
        rc, _, force = self._contact(U, d, False)
        r[:self.layer.nu] += rc
        return r, force

    def system(self, U, d):
        L = self.layer
        ru, rp, Kuu, Kup = self._element_arrays(U, True)
        r = self._scatter_vec(ru, rp)
        rc, Kc, force = self._contact(U, d, True)
        r[:L.nu] += rc
        eu, ep = self.edu.T, self.edp.T
        n = L.nu + L.np
        rows = [np.repeat(eu[:, :, None], eu.shape[1], 2).ravel(),
                np.repeat(eu[:, :, None], ep.shape[1], 2).ravel(),
                np.repeat(L.nu + ep[:, :, None], eu.shape[1], 2).ravel()]
        cols = [np.repeat(eu[:, None, :], eu.shape[1], 1).ravel(),
                L.nu + np.repeat(ep[:, None, :], eu.shape[1], 1).ravel(),
                np.repeat(eu[:, None, :], ep.shape[1], 1).ravel()]
        vals = [Kuu.ravel(), Kup.ravel(), Kup.transpose(0, 2, 1).ravel()]
        M = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n)).tocsc()
        Kc = Kc.tocsc()
        Kc.resize((n, n))
        return (M + Kc).tocsc(), r, force

    # -- solution --------------------------------------------------------------
    def _newton(self, d, U0, max_iter=40, tol=1e-5, rtol=1e-6, stall_after=15, stall_rtol=1e-4):
        """Newton at depth d.  Converged when the last step is below tol (relative to
        max(1, d) mm) and the free residual below rtol x max(1, F); after ``stall_after``
        iterations a residual below stall_rtol x max(1, F) is accepted (the penalty's
        switching of nodes at the contact edge can stall the last digits)."""
        free = self.layer.free
        U = U0.copy()
        for it in range(max_iter):
            M, r, _ = self.system(U, d)
            rf = r[free]
            rn = np.linalg.norm(rf)
            du = np.zeros_like(U)
            du[free] = -splu(M[free][:, free].tocsc(), permc_spec="COLAMD").solve(rf)
            if not np.all(np.isfinite(du)):
                raise RuntimeError("singular tangent")
            alpha = 1.0
            for _ in range(8):
                Ut = U + alpha * du
                rt, force = self.residual(Ut, d)
                rtn = np.linalg.norm(rt[free])
                if np.isfinite(rtn) and (rtn <= (1 - 1e-4 * alpha) * rn or rtn < 1e-12):
                    break
                alpha *= 0.5
            U = Ut
            self.newton_iters += 1
            step = alpha * np.max(np.abs(du[:self.layer.nu]))
            if self.verbose:
                print(f"    d={d:.4f} it={it} |r|={rtn:.3e} alpha={alpha:g} step={step:.3e} "
                      f"F={force:.6g}", flush=True)
            if (step < tol * max(1.0, d) and rtn < rtol * max(1.0, force)) or rtn < 1e-11:
                return U, force
            if it >= stall_after and rtn < stall_rtol * max(1.0, force):
                self.stalled += 1
                self.worst_residual = max(self.worst_residual, rtn / max(1.0, force))
                return U, force
        raise RuntimeError(f"Newton did not converge at d = {d} (|r| = {rtn:.3e})")

    def solve_depth(self, d, U0):
        """Newton at depth d from U0; returns (U, force) or raises RuntimeError."""
        return self._newton(d, U0)

    def run(self, depths, step=0.25, min_step=0.25 / 16, penalty_check=None, on_depth=None):
        """Forces (mN) at increasing depths, stepping d by at most ``step``.

        If Newton fails even with the smallest step, the remaining depths are NaN and
        ``self.max_depth`` is the last converged depth.

        With ``penalty_check`` = f, each tabulated depth is also re-solved (from the
        converged state, without affecting the continuation) with the penalty times f;
        those forces are left in ``self.checked``."""
        out = []
        self.checked = []
        self.max_depth = 0.0
        U = np.zeros_like(self.U)
        Uprev, dprev = U.copy(), 0.0
        dcur = 0.0
        for dt in depths:
            h = step
            while dcur < dt - 1e-12:
                dn = min(dt, dcur + h)
                # predictor: linear extrapolation of the last increment
                guess = U
                if dcur > dprev:
                    guess = U + (U - Uprev) * (dn - dcur) / (dcur - dprev)
                try:
                    Un, force = self.solve_depth(dn, guess)
                except (RuntimeError, FloatingPointError):
                    h /= 2
                    if h < min_step:
                        break
                    continue
                Uprev, dprev = U, dcur
                U, dcur = Un, dn
                h = min(step, 2 * h)
            if dcur < dt - 1e-12:
                out += [np.nan] * (len(depths) - len(out))
                break
            self.max_depth = dt
            out.append(force)
            if on_depth is not None:
                on_depth(dt, force)
            if penalty_check:
                eps = self.penalty
                self.penalty = eps * penalty_check
                try:
                    self.checked.append(self.solve_depth(dt, U)[1])
                finally:
                    self.penalty = eps
        self.U = U
        return np.array(out)
