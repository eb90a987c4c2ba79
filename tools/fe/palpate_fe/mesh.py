"""Graded triangular meshes of the axisymmetric layer r in [0, W], z in [-h, 0].

The mesh starts from a tensor-product grid graded geometrically away from the
indentation site and is then refined locally (scikit-fem's red-green-blue refinement)
until each triangle is no larger than a target size:

* ``contact``: in the contact zone near the surface (r <= 5.5 mm, z >= -1.5 mm);
* ``nodule``: in a band of width ``band`` around the inclusion's boundary (a circle in
  the r-z plane, centre on the axis at z = -(5 + D/2), radius D/2);
* ``near``: in the box r <= 10 mm, z >= -(5 + D + 3) mm (and everywhere near the axis
  down to the nodule);
* elsewhere the base grid, whose cells grow by ``growth`` per cell up to ``far``.

The inclusion is not meshed conformingly: its modulus is assigned at the quadrature
points (see ``modulus_field``); the band refinement keeps the interface error small,
and the refinement study in ``validate`` measures it.
"""
from dataclasses import dataclass

import numpy as np
from skfem import MeshTri

NODULE_TOP = 5.0  # mm, depth of the inclusion's top below the surface


@dataclass(frozen=True)
class MeshSizes:
    """Target element sizes (mm); ``scale`` multiplies all of them (0.5 = refined x2)."""

    contact: float = 0.05
    nodule: float = 0.1
    near: float = 0.4
    base: float = 0.8
    far: float = 20.0
    growth: float = 1.3
    band: float = 0.6

    def scaled(self, s):
        return MeshSizes(self.contact * s, self.nodule * s, self.near * s, self.base * s,
                         self.far * s, self.growth, self.band)


PRODUCTION = MeshSizes()
LARGE = MeshSizes(contact=0.1, nodule=0.2, near=0.6, base=1.2, far=20.0, band=0.8)
COARSE = MeshSizes(contact=0.1, nodule=0.25, near=0.8, base=1.6, far=30.0, growth=1.4, band=0.8)


def graded(length, fine_end, base, growth, far):
    """1D coordinates 0 .. length: uniform ``base`` up to fine_end, then geometric growth."""
    n = max(1, int(np.ceil(fine_end / base)))
    xs = list(np.linspace(0.0, fine_end, n + 1))
    step = fine_end / n
    while xs[-1] < length:
        step = min(step * growth, far)
        xs.append(xs[-1] + step)
    xs = np.array(xs)
    # stretch the graded part so that the last coordinate is exactly `length`
    if xs[-1] != length:
        tail = xs > fine_end
        if tail.sum() >= 2 and xs[-2] > fine_end:
            xs = xs[:-1]
            tail = xs > fine_end
        if tail.any():
            xs[tail] = fine_end + (xs[tail] - fine_end) * (length - fine_end) / (xs[-1] - fine_end)
        else:
            xs[-1] = length
    return xs


def nodule_geometry(D):
    """(centre z, radius) of the inclusion in the r-z plane; D = 0 for none."""
    return -(NODULE_TOP + D / 2.0), D / 2.0


def _target(mid, h, D, s: MeshSizes):
    r, z = mid
    t = np.full(r.shape, np.inf)
    near_depth = -(NODULE_TOP + D + 3.0) if D > 0 else -6.0
    in_near = (r <= 10.0) & (z >= near_depth)
    t[in_near] = s.near
    in_contact = (r <= 5.5) & (z >= -1.5)
    t[in_contact] = np.minimum(t[in_contact], s.contact)
    if D > 0:
        zc, rad = nodule_geometry(D)
        dist = np.abs(np.hypot(r, z - zc) - rad)
        in_band = dist <= s.band / 2.0
        t[in_band] = np.minimum(t[in_band], s.nodule)
    return t


def build_mesh(h, D=0.0, W=None, sizes: MeshSizes = PRODUCTION, max_passes=12):
    """The graded, locally refined MeshTri for a layer of thickness h (mm)."""
    if W is None:
        W = max(5.0 * h, 100.0)
    box_r = 11.0
    box_z = min(h, (NODULE_TOP + D + 4.0) if D > 0 else 7.0)
    rs = graded(W, box_r, sizes.base, sizes.growth, sizes.far)
    zs = -graded(h, box_z, sizes.base, sizes.growth, sizes.far)[::-1]
    m = MeshTri.init_tensor(rs, zs)
    for _ in range(max_passes):
        p, t = m.p, m.t
        # element size: longest edge; target: smallest over the vertices and centroid
        e = [np.linalg.norm(p[:, t[i]] - p[:, t[(i + 1) % 3]], axis=0) for i in range(3)]
        size = np.max(e, axis=0)
        tgt = np.min([_target(p[:, t[i]], h, D, sizes) for i in range(3)]
                     + [_target(p[:, t].mean(axis=1), h, D, sizes)], axis=0)
        mark = np.nonzero(size > 1.05 * tgt * np.sqrt(2.0))[0]
        if mark.size == 0:
            break
        m = m.refined(mark)
    return m
