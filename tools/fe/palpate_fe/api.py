"""One configuration's force curve, small or large strain."""
import time

import numpy as np

from .common import parse_k
from .large import LargeStrain
from .mesh import COARSE, LARGE, PRODUCTION, build_mesh
from .small import SmallStrain

SIZES = {"production": PRODUCTION, "large": LARGE, "coarse": COARSE,
         # the large-strain mesh coarsened x2 (validate: within 0.03 % of "large" without
         # a nodule, d = 1-4 mm)
         "large-x2": LARGE.scaled(2.0)}


def curve(strain, h, D, K, depths, sizes=None, scale=1.0, W=None, penalty=1.0e3,
          penalty_check=None, verbose=False, on_depth=None):
    """Forces (mN at E_bg = 1 kPa) at the given depths, and a dict of run facts."""
    t0 = time.time()
    if sizes is None:
        sizes = PRODUCTION if strain == "small" else LARGE
    if isinstance(sizes, str):
        sizes = SIZES[sizes]
    sizes = sizes.scaled(scale) if scale != 1.0 else sizes
    mesh = build_mesh(h, D, W=W, sizes=sizes)
    k = parse_k(K)
    info = dict(strain=strain, h=h, D=D, K=K, elements=int(mesh.t.shape[1]))
    if strain == "small":
        m = SmallStrain(mesh, h, D, k)
        F = m.forces(depths)
        info.update(dofs=int(m.ndofs), contact_candidates=int(m.C.shape[0]))
    elif strain == "large":
        m = LargeStrain(mesh, h, D, k, penalty=penalty)
        m.verbose = verbose
        F = m.run(depths, penalty_check=penalty_check, on_depth=on_depth)
        info.update(dofs=int(m.ndofs), newton_iterations=int(m.newton_iters),
                    penalty_kpa_per_mm=penalty, max_depth=m.max_depth,
                    stalled_steps=int(m.stalled), worst_stalled_residual=m.worst_residual)
        if penalty_check:
            info["penalty_checked"] = list(map(float, m.checked))
    else:
        raise ValueError(strain)
    info["seconds"] = round(time.time() - t0, 2)
    return np.asarray(F, dtype=float), info
