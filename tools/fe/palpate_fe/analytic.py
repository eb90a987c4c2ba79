"""Closed-form references for a rigid sphere indenting an incompressible solid.

All functions take the Young's modulus E (kPa), the sphere radius R (mm) and the depth
d (mm), and return the force in mN (1 kPa x 1 mm^2 = 1 mN = 1e-3 N).

Sources:
* Hertz (paraboloid, half-space): F = 4/3 E* sqrt(R) d^(3/2), E* = E / (1 - nu^2);
  K. L. Johnson, Contact Mechanics, Cambridge University Press 1985, section 4.2.
  At nu = 0.5: F = 16/9 E sqrt(R) d^(3/2).
* Sneddon (exact sphere profile, frictionless, linear elasticity, half-space):
  I. N. Sneddon, Int. J. Eng. Sci. 3 (1965) 47-57:
  d = a/2 ln((R+a)/(R-a)),  F = E/(2(1-nu^2)) [(a^2+R^2) ln((R+a)/(R-a)) - 2 a R].
* Dimitriadis et al., Biophys. J. 82 (2002) 2798-2810, eq. 12 (bonded incompressible
  layer of thickness h): F = F_Hertz (1 + 1.133 chi + 1.283 chi^2 + 0.769 chi^3
  + 0.0975 chi^4), chi = sqrt(R d)/h.
"""
import math

from scipy.optimize import brentq

NU = 0.5


def hertz(d, E=1.0, R=4.0, nu=NU):
    """Hertz force (mN) of a paraboloid of tip radius R at depth d on a half-space."""
    return 4.0 / 3.0 * E / (1.0 - nu * nu) * math.sqrt(R) * d ** 1.5


def sneddon_radius(d, R=4.0):
    """Contact radius a (mm) of Sneddon's sphere solution at depth d (always a < R)."""
    if d <= 0:
        return 0.0
    f = lambda a: 0.5 * a * math.log((R + a) / (R - a)) - d
    return brentq(f, 1e-12 * R, R * (1.0 - 1e-15), xtol=1e-14, rtol=1e-14)


def sneddon(d, E=1.0, R=4.0, nu=NU):
    """Sneddon's exact frictionless sphere force (mN) on a half-space at depth d."""
    if d <= 0:
        return 0.0
    a = sneddon_radius(d, R)
    L = math.log((R + a) / (R - a))
    return E / (2.0 * (1.0 - nu * nu)) * ((a * a + R * R) * L - 2.0 * a * R)


def dimitriadis_factor(d, h, R=4.0):
    """Dimitriadis et al. (2002) eq. 12 correction factor F_layer/F_Hertz (bonded, nu = 0.5)."""
    chi = math.sqrt(R * d) / h
    return 1 + 1.133 * chi + 1.283 * chi ** 2 + 0.769 * chi ** 3 + 0.0975 * chi ** 4


def dimitriadis(d, h, E=1.0, R=4.0):
    """Dimitriadis et al. (2002) bonded-layer force (mN)."""
    return hertz(d, E, R) * dimitriadis_factor(d, h, R)
