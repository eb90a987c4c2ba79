"""Shared pieces: the modulus field, the bases and the boundary dofs of the layer."""
import numpy as np
from skfem import Basis, ElementTriP1, ElementTriP2, ElementVector

from .mesh import nodule_geometry

RIGID_K = 1.0e4  # modulus ratio used for a "rigid" inclusion
R_SPHERE = 4.0   # mm, indenter radius
TWO_PI = 2.0 * np.pi


def parse_k(k):
    """'rigid' -> RIGID_K, else float."""
    if isinstance(k, str) and k.strip().lower() == "rigid":
        return RIGID_K
    return float(k)


def modulus_field(x, D, K):
    """Modulus ratio E(x)/E_bg at points x (2, ...): K inside the inclusion, 1 outside.

    The inclusion is the ball of diameter D centred on the axis with its top 5 mm
    below the surface; the value is assigned per quadrature point (no conforming mesh).
    """
    ratio = np.ones(x.shape[1:])
    if D > 0:
        zc, rad = nodule_geometry(D)
        inside = np.hypot(x[0], x[1] - zc) < rad
        ratio[inside] = K
    return ratio


class Layer:
    """Taylor-Hood P2/P1 bases on an axisymmetric layer mesh and its boundary dofs."""

    def __init__(self, mesh, h, intorder=4):
        self.mesh = mesh
        self.h = h
        self.ub = Basis(mesh, ElementVector(ElementTriP2()), intorder=intorder)
        self.pb = Basis(mesh, ElementTriP1(), intorder=intorder)
        self.nu = self.ub.N
        self.np = self.pb.N
        tol = 1e-9
        bottom = self.ub.get_dofs(lambda x: x[1] < -h + tol)
        axis = self.ub.get_dofs(lambda x: x[0] < tol)
        fixed = np.union1d(bottom.all(), axis.all("u^1"))
        self.fixed = fixed
        free_u = np.setdiff1d(np.arange(self.nu), fixed)
        self.free = np.concatenate([free_u, self.nu + np.arange(self.np)])
        top = self.ub.get_dofs(lambda x: x[1] > -tol)
        tr = top.all("u^1")
        tz = top.all("u^2")
        locs = self.ub.doflocs
        tr = tr[np.argsort(locs[0, tr])]
        tz = tz[np.argsort(locs[0, tz])]
        assert np.allclose(locs[:, tr], locs[:, tz])
        self.top_r = tr          # u_r dofs of the top surface nodes, by increasing r
        self.top_z = tz          # u_z dofs, same nodes
        self.top_x = locs[0, tz]  # their radii
