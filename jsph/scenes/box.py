"""A uniform ideal gas at rest in a closed box (2D or 3D): the walls' rest test.

The fluid fills [0, 1]^dim on a square (cubic) lattice of spacing s = 1 / n, half a spacing
inside the wall planes; wall particles (``lj``, ``dynamic``, ``adami``) continue the lattice
outwards as deep as the kernel support.  A wall treatment that works keeps the gas at rest.
"""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np

from .. import boundaries as bd
from .. import kernels
from .. import neighbours as nb
from ..boundaries import FLUID, WALL, Plane, Walls
from ..eos import IdealGas
from ..scene import Scene
from ..state import Params, Particles
from .common import wall_lattice

__all__ = ["build"]


def build(
    *,
    dim: int = 2,
    n: int = 20,
    boundary: str = "ghost",
    rho: float = 1.0,
    p: float = 1.0,
    eta: float = 1.2,
    wall_d: float = 1.0,
    skin: float | None = None,
    h_growth: float = 2.0,
    pair_once: bool = True,
    native: bool = False,
    dtype=jnp.float64,
):
    """Scene, Particles, Params and search of the gas box (``boundary`` as in the pipe).

    ``h_growth``: the search's cut-off is the kernel support of ``h_growth`` times the initial
    h (room for h to grow where walls leave the density deficient).  It sets the cell size,
    and with it the cost of a list rebuild (about its cube).  ``pair_once``: with ghost walls,
    evaluate each pair once (``integrate.pair_once``) instead of from both sides.
    ``native``: the compiled pair sums and neighbour search (``jsph.native``; every wall
    treatment); with ``pair_once`` these evaluate each pair once too
    (``GridNeighbours(mirror=)``).
    ``skin`` (in units of h): 0.5 by default, 0.3 with ``native``, whose rebuild is 15x
    cheaper.  Measured on the 3D box of 97 336 particles, float32, one core, native (both
    sides of each pair): skin 0.5 h, 0.261 s/step (98.6 pairs a row, a rebuild every 30
    steps); 0.35 h, 0.194; 0.3 h, 0.192 (80.4 pairs, every 15 steps); 0.2 h, 0.197; 0.1 h,
    0.214 (every 5 steps).
    """
    if dim not in (2, 3):
        raise ValueError(f"the box is 2D or 3D, got dim={dim}")
    if n < 4:
        raise ValueError(f"need at least 4 particles across, got n={n}")
    tr = set(boundary.split("+"))
    if not tr <= {"ghost", "dynamic", "adami", "lj"} or {"dynamic", "adami"} <= tr:
        raise ValueError(
            f"boundary must combine ghost, lj and one of dynamic, adami; got {boundary!r}"
        )
    layered = bool(tr & {"dynamic", "adami"})  # wall layers as deep as the kernel support
    kern = kernels.CubicSpline()
    s = 1.0 / n
    h = eta * s
    supp = kern.support * h
    ticks = (np.arange(n) + 0.5) * s
    fluid = np.array(list(itertools.product(ticks, repeat=dim)))
    pts, kinds = [fluid], [np.full(len(fluid), FLUID)]
    if layered or "lj" in tr:
        layers = int(np.ceil(supp / s)) if layered else 2
        wall = wall_lattice((n,) * dim, s, layers)
        pts.append(wall)
        kinds.append(np.full(len(wall), WALL))
    x = np.concatenate(pts)
    kind = np.concatenate(kinds)
    m = rho * s**dim
    particles = Particles.create(
        x=jnp.asarray(x, dtype),
        v=jnp.zeros(x.shape, dtype),
        rho=rho,
        e=p / (0.4 * rho),
        m=m,
        h=h,
        mobile=kind == FLUID,
        kind=kind,
    )
    skin_len = (0.3 if native else 0.5) * h if skin is None else skin * h
    surfaces = tuple(
        Plane(axis=a, position=pos, side=sd)
        for a in range(dim)
        for pos, sd in ((0.0, 1), (1.0, -1))
    )
    if not h_growth >= 1:
        raise ValueError(f"h_growth must be >= 1, got {h_growth}")
    r_cut = supp * h_growth
    reach = r_cut + skin_len
    walls = Walls(
        surfaces=surfaces,
        lj="lj" in tr,
        dynamic=layered,
        extrapolate="adami" in tr,
        ghost="ghost" in tr,
        ghost_reach=reach if "ghost" in tr else 0.0,
    )
    if walls.ghost:  # slots per image type: 1.5x the sources of the initial layout, + 16
        walls = bd.sized_for(walls, x, kind)
    scene = Scene(
        dim=dim,
        kernel=kern,
        eos=IdealGas(gamma=1.4),
        density="summation",
        h_mode="adaptive",
        eta=eta,
        dt=None,
        cfl=0.3,
        walls=walls,
        block_rows=1024,  # 14 % less per step at 32^3 in 3D (integrate.blocked)
        native=native,
    )
    pad = 2 * reach + 2 * supp
    # ghost walls only (no wall particles): each pair summed once (integrate.pair_once)
    search = nb.GridNeighbours(
        lo=(-pad,) * dim, hi=(1 + pad,) * dim, r_cutoff=r_cut, skin=skin_len,
        split=pair_once and tr == {"ghost"} and not native, native=native,
        mirror=native and pair_once,
    )  # fmt: skip
    params = Params(wall_d=jnp.asarray(wall_d, dtype), wall_r0=jnp.asarray(s, dtype))
    return scene, particles, params, search
