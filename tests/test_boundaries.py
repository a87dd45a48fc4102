import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jsph import boundaries as bd
from jsph import cli, exact, integrate, native
from jsph.scenes import box
from jsph.scenes import pipe_shock_tube as pst
from jsph.scenes import shock_tube as st


def test_lj_force_is_eq_12():
    r0, d = 0.01, 2.0
    dx = jnp.asarray([[[0.005, 0.0, 0.0], [0.0, 0.02, 0.0]]])  # one inside r0, one beyond
    r = jnp.linalg.norm(dx, axis=-1)
    wall = jnp.asarray([[True, True]])
    acc = bd.lj_acceleration(dx, r, wall, d, r0, 12, 4)
    want = d * (2.0**12 - 2.0**4) / 0.005**2 * 0.005
    np.testing.assert_allclose(np.asarray(acc), [[want, 0.0, 0.0]], rtol=1e-12)
    # linear in D: the derivative is the force per unit D
    g = jax.grad(lambda dd: bd.lj_acceleration(dx, r, wall, dd, r0, 12, 4)[0, 0])(d)
    np.testing.assert_allclose(float(g), want / d, rtol=1e-12)
    assert not bool(jnp.any(bd.lj_acceleration(dx, r, ~wall, d, r0, 12, 4)))


def test_pipe_images_mirror_the_values_they_mirror():
    rng = np.random.default_rng(0)
    radius = 0.02
    ang = rng.uniform(0, 2 * np.pi, 50)
    r = rng.uniform(0.012, 0.0199, 50)
    x = np.stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.1, 0.1, 50)], -1)
    v = rng.normal(size=(50, 3))
    walls = bd.Walls(surfaces=(bd.Pipe(radius),), ghost=True, ghost_capacity=64, ghost_reach=0.01)
    kind = jnp.zeros(50, jnp.int32)
    src, over = bd.select_sources(walls, jnp.asarray(x), kind, 0.01)
    assert not bool(over)
    gx, gv = bd.images(walls, jnp.asarray(x), jnp.asarray(v), src)
    src, gx, gv = np.asarray(src), np.asarray(gx), np.asarray(gv)
    used = src < 50
    assert used.sum() == 50  # all are within 0.01 of the wall
    s = src[used]
    gr = np.hypot(gx[used, 0], gx[used, 1])
    np.testing.assert_allclose(gr, 2 * radius - r[s], rtol=1e-12)
    np.testing.assert_allclose(gx[used, 2], x[s, 2])  # same axial position
    n = x[s, :2] / r[s, None]
    np.testing.assert_allclose(
        np.arctan2(gx[used, 1], gx[used, 0]), ang[s] - 2 * np.pi * (ang[s] > np.pi), atol=1e-12
    )
    vn, gvn = np.sum(v[s, :2] * n, 1), np.sum(gv[used, :2] * n, 1)
    np.testing.assert_allclose(gvn, -vn, atol=1e-12)  # normal velocity reversed
    np.testing.assert_allclose(
        gv[used, :2] - gvn[:, None] * n, v[s, :2] - vn[:, None] * n, atol=1e-12
    )
    np.testing.assert_allclose(gv[used, 2], v[s, 2])
    field = jnp.asarray(rng.uniform(size=50))
    np.testing.assert_array_equal(
        np.asarray(bd.extend(field, jnp.asarray(src)))[50:][used], np.asarray(field)[s]
    )


def test_box_corner_gets_face_and_corner_images():
    walls = bd.Walls(
        surfaces=(
            bd.Plane(0, 0.0, 1),
            bd.Plane(0, 1.0, -1),
            bd.Plane(1, 0.0, 1),
            bd.Plane(1, 1.0, -1),
        ),
        ghost=True,
        ghost_capacity=4,
        ghost_reach=0.1,
    )
    x = jnp.asarray([[0.05, 0.02], [0.5, 0.5]])
    v = jnp.asarray([[1.0, 2.0], [0.0, 0.0]])
    src, _ = bd.select_sources(walls, x, jnp.zeros(2, jnp.int32), 0.1)
    gx, gv = bd.images(walls, x, v, src)
    got = {
        tuple(np.round(np.asarray(p), 12)): tuple(np.asarray(q))
        for p, q, s in zip(gx, gv, np.asarray(src), strict=True)
        if s < 2
    }
    assert got == {
        (-0.05, 0.02): (-1.0, 2.0),
        (0.05, -0.02): (1.0, -2.0),
        (-0.05, -0.02): (-1.0, -2.0),
    }


# Rest test: a uniform gas in a closed 2D box over t = 0.5 (0.6 sound crossings of the box,
# c = 1.18).  Bounds are on max |v| over all saved frames; LJ walls leave the near-wall
# density deficient (the kernel is truncated), which drives a transient of 0.74 (measured;
# without eq. (12)'s rate in the step, 0.42 in 62 steps, but 0.66 at CFL 0.1 and 0.05: the
# long steps had cut the wall collisions short).
# The generalised wall (adami): 8.9e-5 (dynamic 3.9e-5).
@pytest.mark.parametrize(
    ("boundary", "vmax"), [("ghost", 1e-12), ("dynamic", 1e-3), ("adami", 1e-3), ("lj", 0.85)]
)
@pytest.mark.slow
def test_gas_at_rest_stays_at_rest_in_a_box(boundary, vmax):
    scene, p, params, search = box.build(dim=2, n=16, boundary=boundary)
    res = integrate.run(scene, p, params, t_end=0.5, search=search)
    speeds = [np.abs(f["v"][f["mobile"]]).max() for f in res.frames]
    assert max(speeds) < vmax
    assert res.leaked == 0


def test_lj_frequency_is_the_force_stiffness_and_the_closing_rate():
    d, r0 = 2.0, 0.01
    r = jnp.array([[0.008, 0.015, 0.009]])
    dx = r[..., None]  # 1D pairs, x_a - x_b = r
    wall = jnp.array([[True, True, False]])

    def mag(rr):  # |f| of eq. (12)
        return d * ((r0 / rr) ** 12 - (r0 / rr) ** 4) / rr

    stiffness = -float(jax.grad(mag)(0.008))
    at_rest = bd.lj_frequency(dx, r, jnp.zeros((1, 3, 1)), wall, d, r0, 12, 4)
    assert float(at_rest[0]) == pytest.approx(np.sqrt(stiffness), rel=1e-12)
    # the pair at 1.5 r0 (no force yet) closing at speed 3: rate n1 w / r0 = 3600 > 2 350
    closing = jnp.array([[[0.0], [-3.0], [0.0]]])
    w = bd.lj_frequency(dx, r, closing, wall, d, r0, 12, 4)
    assert float(w[0]) == pytest.approx(12 * 3.0 / r0, rel=1e-12) and float(w[0]) > np.sqrt(
        stiffness
    )


def test_reflected_shock_on_an_lj_wall_holds_and_matches_the_exact_state():
    """Gas at speed 1 onto an LJ wall: comes to rest behind the reflected shock, none through."""
    res = st.run(st.problem("wall"))
    assert res["crossed"] == 0 and res["leaked"] == 0
    # measured: L1 rho 0.0115, v 3.7e-5 (the mirror-image wall: 0.0047, 1.4e-5)
    assert res["l1"]["rho"] < 0.02 and res["l1"]["v"] < 1e-3


def test_reflected_shock_on_a_generalised_wall_holds_and_matches_the_exact_state():
    """The generalised wall (the gas's pressure and energy extrapolated onto the wall
    particles, their mass at fixed volume): the shocked gas at rest, none through, and the
    wall particles carrying the gas's state beside them."""
    res = st.run(st.problem("wall", wall="adami"))
    assert res["crossed"] == 0 and res["leaked"] == 0
    # measured: L1 rho 0.00570, v 1.5e-5, p 0.00173, energy drift 6.8e-5 (with the wall's own
    # h, not the gas's: 0.00333, 3.0e-5, 0.00368, 1.1e-4); the mirror image (the symmetric
    # tube) 0.00471, 1.4e-5, 0.00188; the dynamic wall 0.089, 0.077, 0.21
    assert res["l1"]["rho"] < 0.008 and res["l1"]["v"] < 1e-4 and res["l1"]["p"] < 0.003
    assert abs(res["energy_drift"]) < 5e-4  # the wall does no work (v_w = 0 in eq. 8: 7.9e-4)
    last = res["frames"][-1]
    x = last["x"][:, 0]
    # well within the fluid's reach (the walls carry the compressed gas's h: one lies there)
    wall = ~last["mobile"] & (x > 0) & (x < 2 * last["h"])
    star = exact.star_state(*st.problem("wall").riemann())  # the gas at rest behind the shock
    assert wall.sum() >= 1
    # the pressure is what is extrapolated: measured 2.864 against p* = 2.927, as the last gas
    # particle's
    p_wall = 0.4 * last["rho"][wall] * last["e"][wall]
    np.testing.assert_allclose(p_wall, star.p, rtol=0.1)


def test_wall_extrapolation_is_shepard_with_the_hydrostatic_lift():
    """Adami et al.'s eq. (27) on a column of fluid above two wall points, from the fluid's
    rows onto the wall columns: a uniform field comes back unchanged, a linear one as the
    kernel-weighted mean of its sources, and the pressure gains rho g . (x_w - x_a)."""
    from jsph import kernels, physics

    # the fluid first (three points), then the wall points; every point has a row, as in the
    # 1D search, and only the fluid's rows are sources
    x = jnp.array([[0.0, 0.05], [0.0, 0.1], [0.0, 0.15], [0.0, -0.1], [0.0, -0.05]])
    target = jnp.array([False, False, False, True, True])
    idx = jnp.array([[1, 2, 3, 4], [0, 2, 3, 4], [0, 1, 3, 4], [0, 1, 2, 4], [0, 1, 2, 3]])
    h = jnp.full(5, 0.12)  # support 0.24: each wall point is in reach of two or three rows
    pairs = physics.geometry(x, h, idx, kernels.CubicSpline(), 2)
    ones, lin, rho = jnp.ones(5), x[:, 1], jnp.full(5, 2.0)
    g = jnp.array([0.0, -9.81])
    fluid = ~target
    den, (u, y, v), lift = physics.wall_extrapolation(pairs, fluid, target, (ones, lin, x), rho, g)
    w = np.zeros((5, 3))  # W between wall column b and fluid row a, from the rows' pairs
    for a in range(3):
        for k, b in enumerate(np.asarray(idx[a])):
            w[b, a] = float(pairs.w[a, k]) if b >= 3 else 0.0
    np.testing.assert_allclose(den, w.sum(1), rtol=1e-14)
    assert float(den[3]) > 0 and float(den[4]) > 0 and np.all(np.asarray(den[:3]) == 0)
    np.testing.assert_allclose(u[3:], 1.0, rtol=1e-14)
    mean_y = (w[3:] * np.asarray(lin[:3])).sum(1) / w[3:].sum(1)
    np.testing.assert_allclose(y[3:], mean_y, rtol=1e-14)
    np.testing.assert_allclose(v[3:, 1], mean_y, rtol=1e-14)  # a vector field alike
    # lift = rho g . (x_w - <x_a>): g points down, the sources lie above: the wall's p rises
    np.testing.assert_allclose(lift[3:], 2.0 * 9.81 * (mean_y - np.asarray(x[3:, 1])),
                               rtol=1e-12)  # fmt: skip
    assert float(lift[3]) > float(lift[4]) > 0


def test_generalised_wall_options_are_checked():
    with pytest.raises(ValueError, match="extrapolate"):
        bd.Walls(surfaces=(bd.Plane(0, 0.0, 1),), extrapolate=True)
    with pytest.raises(ValueError, match="extrapolate"):
        bd.Walls(surfaces=(bd.Plane(0, 0.0, 1),), dynamic=True, ghost=True, ghost_reach=0.1,
                 extrapolate=True)  # fmt: skip
    with pytest.raises(ValueError, match="one of dynamic, adami"):
        box.build(dim=2, n=8, boundary="dynamic+adami")
    from jsph.scenes import dam_break as db

    with pytest.raises(ValueError, match="whole number of spacings"):
        db.build(db.DamBreak(n=10, tank_length=5.25))  # the wall lattice would miss the plane
    with pytest.raises(ValueError, match="boundary must be one of"):
        db.DamBreak(boundary="lj").validate()


@pytest.mark.slow
def test_a_leak_through_a_dynamic_wall_is_counted():
    """The dynamic wall lets the reflected shock's gas through: the frames show particles
    beyond x = 0, and ``crossed`` counts at least as many (measured: 9)."""
    res = st.run(st.problem("wall", wall="dynamic"))
    seen = max(int(np.sum((f["x"][:, 0] > 0) & f["mobile"])) for f in res["frames"])
    assert seen > 0 and res["crossed"] >= seen and res["leaked"] >= seen


def test_wall_options_are_checked_before_compiling():
    with pytest.raises(ValueError, match="layout='centred'"):
        st.problem("wall", layout="book").validate()
    with pytest.raises(ValueError, match="end at or before 0"):
        st.problem("wall", window=(-0.1, 0.1)).validate()
    with pytest.raises(ValueError, match="wall must be one of"):
        st.problem("wall", wall="ghost").validate()


def test_backstop_crossings_are_counted_before_the_reflection():
    """Ghost walls in a pipe of gas at rest: the backstop puts back what crosses r = R
    (leaked 0), and ``crossed`` counts those particles before it acted (measured: 84, on the
    FCC layout; on rings none crosses by t = 0.02)."""
    cfg = pst.PipeShockTube(boundary="ghost", left=(1.0, 0.0, 1.0), right=(1.0, 0.0, 1.0),
                            n_fluid=1000, length=0.1, window=(-0.05, 0.05), t_end=0.02,
                            layout="fcc")  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    res = integrate.run(scene, p, params, t_end=cfg.t_end, search=search)
    assert res.leaked == 0 and res.reflections > 0
    assert 0 < res.crossed <= res.reflections


def test_pipe_backstop_off_reflects_nothing():
    args = cli.build_parser().parse_args(["pipe-shock-tube", "--backstop", "off"])
    assert args.backstop is False
    cfg = pst.PipeShockTube(boundary="ghost", n_fluid=500, length=0.05, window=(-0.04, 0.04),
                            backstop=args.backstop)  # fmt: skip
    assert pst.build(cfg)[0].walls.reflect == ()
    assert pst.build(cfg.replace(backstop=True))[0].walls.reflect == (0, 1, 2)
    # by default on where the wall needs it (ghost walls), off where it holds by itself
    assert pst.build(cfg.replace(backstop=None))[0].walls.reflect == (0, 1, 2)
    assert pst.build(cfg.replace(backstop=None, boundary="adami"))[0].walls.reflect == ()


def test_leak_is_counted_when_the_wall_has_no_force():
    scene, p, params, search = box.build(dim=2, n=16, boundary="lj", wall_d=0.0)
    p = p._replace(v=jnp.where(p.mobile[:, None], jnp.asarray([1.0, 0.0]), 0.0))  # flow at x = 1
    res = integrate.run(scene, p, params, t_end=0.06, search=search)
    fr = res.frames[-1]
    outside = bd.outside(scene.walls, fr["x"]) & (fr["kind"] == bd.FLUID)
    assert res.leaked >= outside.sum() >= 16  # at least the column next to the wall is out


def _still_pipe(boundary):
    return pst.PipeShockTube(
        boundary=boundary,
        left=(1.0, 0.0, 1.0),
        right=(1.0, 0.0, 1.0),
        n_fluid=3000,
        length=0.15,
        window=(-0.1, 0.1),
        t_end=0.05,
    )


# Rest test in the pipe: uniform gas, t = 0.05 (a sound crossing of 1.5 pipe diameters).
# A ring lattice is not an equilibrium near the axis (its neighbourhoods lack an FCC
# lattice's inversion symmetry), so the gas there stirs; measured max |v| (c = 1.18), none
# across r = R: ghost 0.045, dynamic 0.043, adami 0.045, lj+ghost 0.042, lj+dynamic 0.042
# (on FCC lattices cut at r = R, the gas relaxed near the wall instead: ghost 0.091, adami
# 0.0092 by t = 0.05 but 0.071 by t = 0.2, where the rings' stays 0.046).
@pytest.mark.parametrize(
    ("boundary", "vmax"),
    [
        ("ghost", 0.07),
        ("dynamic", 0.07),
        ("adami", 0.07),
        ("lj+ghost", 0.07),
        ("lj+dynamic", 0.07),
        pytest.param(
            "lj",
            0.15,
            marks=pytest.mark.xfail(
                strict=True,
                reason="LJ walls alone (D=1) hold the gas (none across) but do not fill the "
                "kernels of the gas beside them: its density falls short there and the gas "
                "at rest streams outwards, max |v| 0.79 by t=0.05",
            ),
        ),
    ],
)
@pytest.mark.slow
def test_gas_at_rest_stays_at_rest_in_the_pipe(boundary, vmax):
    scene, p, params, search = pst.build(_still_pipe(boundary))
    res = integrate.run(scene, p, params, t_end=0.05, search=search)
    speeds = [np.abs(f["v"][f["mobile"]]).max() for f in res.frames]
    assert max(speeds) < vmax
    assert res.leaked == 0
    # nothing crosses r = R by t = 0.05 (measured 0 with every wall here; on FCC lattices
    # ghost walls let 452 particles through, which their backstop put back)
    assert res.crossed == 0


@pytest.mark.slow
def test_pipe_overflow_reallocates_and_matches_a_roomy_run():
    # XLA's search: its lists at capacity x1 overflow in this run, by t = 0.009 (the compiled
    # search's, which auto would pick, did not by t = 0.03: measured, 0 reallocations); the
    # compiled sums over its lists, which is faster and reallocates the same way
    # (the FCC layout: on the rings the same lists had room to t = 0.009)
    cfg = pst.PipeShockTube(boundary="ghost", n_fluid=3000, length=0.15, window=(-0.1, 0.1),
                            t_end=0.009, native=False, layout="fcc")  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    scene = dataclasses.replace(scene, native=native.auto())
    tight = dataclasses.replace(search, capacity_multiplier=1.0)
    roomy = dataclasses.replace(search, capacity_multiplier=2.0)
    a = integrate.run(scene, p, params, t_end=cfg.t_end, search=tight, keep_frames=False)
    b = integrate.run(scene, p, params, t_end=cfg.t_end, search=roomy, keep_frames=False)
    assert a.reallocations > 0 and b.reallocations == 0
    for k in ("x", "v", "rho", "e"):
        np.testing.assert_allclose(
            getattr(a.particles, k), getattr(b.particles, k), rtol=1e-12, atol=1e-14
        )


def test_generalised_pipe_walls_lie_on_the_finest_lattice_and_close_the_ends():
    """The generalised wall's particles on the left's lattice along the whole pipe, each of
    its side's density (the right-hand ones a quarter of the fluid's mass, so the wall holds
    the right gas's density at the left's spacing), and plates of them closing both ends."""
    cfg = pst.PipeShockTube(boundary="adami", n_fluid=3000, length=0.15, window=(-0.1, 0.1),
                            layout="fcc")  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    x, m, kind = np.asarray(p.x), np.asarray(p.m), np.asarray(p.kind)
    rho, mobile = np.asarray(p.rho), np.asarray(p.mobile)
    s_l, s_r = cfg.spacings()
    wall = kind == bd.WALL
    assert not np.any(~mobile & ~wall)  # no fixed fluid: the ends are wall plates
    right = wall & (x[:, 2] > 0)
    np.testing.assert_allclose(m[right], cfg.right[0] * s_l**3)
    np.testing.assert_allclose(m[right] / rho[right], s_l**3)  # the left's volume per point
    # nearest neighbours among the right-hand wall points: the left's FCC bond a / sqrt(2)
    w = x[right][:400]
    d = np.linalg.norm(w[:, None] - x[right][None], axis=-1)
    d[d == 0] = np.inf
    np.testing.assert_allclose(d.min(axis=1).min(), s_l * 4 ** (1 / 3) / np.sqrt(2), rtol=1e-9)
    plates = wall & (np.abs(x[:, 2]) > cfg.length)
    assert np.any(x[plates, 2] > 0) and np.any(x[plates, 2] < 0)
    # each side's own lattice (the comparison): the right's wall at its own spacing
    sides = pst.build(cfg.replace(wall_lattice="sides"))[1]
    r2 = np.asarray(sides.kind) == bd.WALL
    np.testing.assert_allclose(np.asarray(sides.m)[r2], np.asarray(sides.m)[0])
    with pytest.raises(ValueError, match="wall_lattice must be one of"):
        pst.build(cfg.replace(wall_lattice="coarse"))


@pytest.mark.slow
def test_lj_pipe_walls_lie_on_the_finest_lattice_close_the_ends_and_hold_the_shock():
    """LJ walls alone: their particles on the left's lattice along the whole pipe and plates
    of them closing the ends, so that neither the left gas streaming past the diaphragm
    nor the gas at the ends finds a gap.  On each side's own lattice, with fixed fluid at
    the ends, 230 of 3 000 particles were beyond r = R by t = 0.012 (the right's gaps, by
    the diaphragm) and the run stopped at t = 0.016; here none crosses."""
    cfg = pst.PipeShockTube(boundary="lj", n_fluid=3000, length=0.15, window=(-0.1, 0.1),
                            t_end=0.03, backstop=False)  # fmt: skip
    scene, p, params, search = pst.build(cfg)
    x, kind, mobile = np.asarray(p.x), np.asarray(p.kind), np.asarray(p.mobile)
    wall = kind == bd.WALL
    assert not np.any(~mobile & ~wall)  # no fixed fluid: the ends are wall plates
    plates = wall & (np.abs(x[:, 2]) > cfg.length) & (np.hypot(x[:, 0], x[:, 1]) < cfg.radius)
    assert np.any(x[plates, 2] > 0) and np.any(x[plates, 2] < 0)
    # the right-hand wall's rings and planes are the left's
    left = x[wall & (x[:, 2] < 0) & (x[:, 2] > -cfg.length)]
    right = x[wall & (x[:, 2] > 0) & (x[:, 2] < cfg.length)]
    r_of = np.unique(np.round(np.hypot(left[:, 0], left[:, 1]), 12))
    r_right = np.unique(np.round(np.hypot(right[:, 0], right[:, 1]), 12))
    np.testing.assert_allclose(r_right[: len(r_of)], r_of)  # (two spacings of its own: deeper)
    dz = np.diff(np.unique(np.round(right[:, 2], 12)))
    np.testing.assert_allclose(dz, cfg.ring_spacings()[0][1], rtol=1e-9)
    res = integrate.run(scene, p, params, t_end=cfg.t_end, search=search, keep_frames=False)
    assert res.crossed == 0 and res.leaked == 0


def test_ring_layout_fits_the_pipe_and_starts_at_the_prescribed_density():
    """The rings: the gas on rings inside r = R and the generalised wall's first ring
    outside it, half a spacing either side (the right-hand wall on the left's rings, its
    planes the left's), and the masses matched so that the summation density at the
    start, as the engine takes it, is the prescribed one away from the diaphragm and the
    ends (on the rings' own masses it is 8 % high on the axis)."""
    cfg = pst.PipeShockTube(boundary="adami", n_fluid=3000, length=0.15, window=(-0.1, 0.1),
                            layout="rings")  # fmt: skip
    (a_l, z_l), (a_r, z_r) = cfg.ring_spacings()
    R = cfg.radius
    assert R / a_l == pytest.approx(round(R / a_l)) and R / a_r == pytest.approx(round(R / a_r))
    # the sides' number densities in the density ratio, 4
    assert (a_r * a_r * z_r) / (a_l * a_l * z_l) == pytest.approx(4.0, rel=0.03)
    scene, p, params, search = pst.build(cfg)
    x, kind, mobile = np.asarray(p.x), np.asarray(p.kind), np.asarray(p.mobile)
    r = np.hypot(x[:, 0], x[:, 1])
    gas = (kind == bd.FLUID) & mobile
    wall = (kind == bd.WALL) & (np.abs(x[:, 2]) < cfg.length)
    left, right = gas & (x[:, 2] < 0), gas & (x[:, 2] > 0)
    np.testing.assert_allclose(r[left].max(), R - a_l / 2, rtol=1e-9)
    np.testing.assert_allclose(r[right].max(), R - a_r / 2, rtol=1e-9)
    np.testing.assert_allclose(r[wall].min(), R + a_l / 2, rtol=1e-9)
    planes = np.unique(np.round(x[wall & (x[:, 2] > 0), 2] / z_l - 0.5, 9))
    np.testing.assert_allclose(planes, np.round(planes))  # the left's planes, continued
    nbrs = integrate.allocate(scene, search, p)
    rho = np.asarray(integrate.density_at(scene, search, p, nbrs, params).rho)
    reach = 2 * cfg.eta * cfg.spacings()[1]
    inner = gas & (np.abs(x[:, 2]) > reach) & (np.abs(x[:, 2]) < cfg.length - reach)
    assert np.abs(rho[inner] / np.asarray(p.rho)[inner] - 1).max() < 0.01
    m = np.asarray(p.m)
    for side in (left, right):
        assert np.ptp(m[side & inner]) / np.median(m[side & inner]) < 0.2


def test_cored_layout_puts_an_fcc_core_inside_three_rings():
    """The default layout: the three rings next to the wall as in the ring layout, inside
    them an FCC core at the rings' number density (a lattice, so the gas at rest on it is
    in equilibrium, as near the axis rings are not), and the summation density at the start
    the prescribed one.  Where the core would be under two ring spacings across (the right
    side here: four rings) the side is rings throughout."""
    cfg = pst.PipeShockTube(boundary="adami", n_fluid=6000, length=0.15, window=(-0.1, 0.1))
    assert cfg.layout == "cored"
    (a_l, z_l), (a_r, z_r) = cfg.ring_spacings()
    R = cfg.radius
    k_l, k_r = round(R / a_l), round(R / a_r)
    assert (k_l, k_r) == (6, 4)
    scene, p, params, search = pst.build(cfg)
    x, kind, mobile = np.asarray(p.x), np.asarray(p.kind), np.asarray(p.mobile)
    r = np.hypot(x[:, 0], x[:, 1])
    gas = (kind == bd.FLUID) & mobile
    left, right = gas & (x[:, 2] < 0), gas & (x[:, 2] > 0)
    r_c = (k_l - pst.OUTER_RINGS) * a_l
    # the rings: at (k + 1/2) a, the outer three on the left, all four on the right
    ring_l = (np.arange(k_l - pst.OUTER_RINGS, k_l) + 0.5) * a_l
    on_ring = np.isclose(r[left, None], ring_l[None], rtol=1e-9, atol=0).any(axis=1)
    np.testing.assert_array_equal(on_ring, r[left] > r_c)
    ring_r = (np.arange(1, k_r) + 0.5) * a_r  # (ring 0 is spread: not at a / 2)
    assert np.isclose(r[right & (r > a_r)][:, None], ring_r[None], rtol=1e-9, atol=0).any(1).all()
    # the core: the FCC lattice of the rings' number density, its bond a_c / sqrt(2) (but
    # stretched along z, 0.5 % here, so that L holds a whole number of its planes), its
    # planes half their spacing dz off the diaphragm and the end
    s_c = (a_l * a_l * z_l) ** (1 / 3)
    core = left & (r < r_c - s_c) & (np.abs(x[:, 2] + 0.05) < 0.02)
    d = np.linalg.norm(x[core][:, None] - x[left][None], axis=-1)
    d[d == 0] = np.inf
    a_c = s_c * 4 ** (1 / 3)
    np.testing.assert_allclose(d.min(axis=1), a_c / np.sqrt(2), rtol=6e-3)
    planes = np.unique(np.round(x[left & (r < r_c - s_c), 2], 12))
    dz = np.diff(planes)
    np.testing.assert_allclose(dz, dz[0], rtol=1e-9)
    np.testing.assert_allclose(dz[0], cfg.length / round(2 * cfg.length / a_c), rtol=1e-9)
    np.testing.assert_allclose([planes[0] + cfg.length, -planes[-1]], dz[0] / 2, rtol=1e-9)
    n_core = np.sum(left & (r < r_c))
    assert n_core * s_c**3 == pytest.approx(np.pi * r_c**2 * cfg.length, rel=0.02)
    # the summation density at the start as the engine takes it (adaptive h): on the
    # right's rings within 1 %; on the left, where the core's cut edge meets the first
    # ring and the masses are matched up to 42 % off the lattice's, within 5 %, 1 % on
    # average (measured: 0.6 % on the right; 4.2 %, mean 0.7 %, masses 0.58-1.36 on the left)
    nbrs = integrate.allocate(scene, search, p)
    rho = np.asarray(integrate.density_at(scene, search, p, nbrs, params).rho)
    reach = 2 * cfg.eta * cfg.spacings()[1]
    inner = gas & (np.abs(x[:, 2]) > reach) & (np.abs(x[:, 2]) < cfg.length - reach)
    err = np.abs(rho / np.asarray(p.rho) - 1)
    assert err[inner & right].max() < 0.01
    assert err[inner & left].max() < 0.05 and err[inner & left].mean() < 0.01
    m = np.asarray(p.m)[inner & left] / (cfg.left[0] * a_l * a_l * z_l)
    assert 0.5 < m.min() and m.max() < 1.5


@pytest.mark.slow
def test_reduced_pipe_shock_tube_holds_and_captures_the_shock():
    """The pipe at a tenth of the default size (3 132 moving fluid particles: the default
    layout is rings throughout at this size, too narrow for a core) with its default wall
    and nothing putting particles back: none crosses r = R or an end plane, and the core is
    within 1.5x of the 1D run at the same axial resolution.

    Measured (generalised walls, rings, 2026-12-21): crossed 0; core L1 rho, v, p, e 0.0149,
    0.0236, 0.0180, 0.0242; velocity plateau 1.9 % from u*.  (On FCC, 4 956 particles:
    0.0062, 0.0089, 0.0072, 0.011, plateau 1.0 %.)
    """
    res = pst.run(pst.PipeShockTube(scale=0.1, backstop=False))
    assert res["crossed"] == 0 and res["leaked"] == 0
    for k in ("rho", "v", "p", "e"):
        assert res["l1_core"][k] <= 1.5 * res["l1_1d"][k], k
        assert res["l1_core"][k] < 0.03, k
    assert res["plateau"]["rel_error"] < 0.03


def test_reflecting_walls_put_crossers_back_and_count_them():
    walls = bd.Walls(surfaces=(bd.Pipe(0.02), bd.Plane(2, 0.6, -1)), reflect=(0, 1))
    x = jnp.asarray([[0.021, 0.0, 0.0], [0.0, 0.0, 0.61], [0.01, 0.0, 0.0]])
    v = jnp.asarray([[1.0, 0.5, 0.2], [0.1, 0.0, 2.0], [1.0, 0.0, 0.0]])
    fluid = jnp.asarray([True, True, True])
    rx, rv, n = bd.reflect_back(walls, x, v, fluid)
    assert int(n) == 2
    np.testing.assert_allclose(
        np.asarray(rx), [[0.019, 0, 0], [0, 0, 0.59], [0.01, 0, 0]], atol=1e-15
    )
    np.testing.assert_allclose(np.asarray(rv), [[-1.0, 0.5, 0.2], [0.1, 0, -2.0], [1.0, 0, 0]])
    assert not bd.outside(walls, rx).any()


# The same in 3D (6^3 fluid particles, t = 0.3): measured max |v| 1.5e-15 (ghost with face,
# edge and corner images), 2.9e-5 (dynamic).
@pytest.mark.parametrize(("boundary", "vmax"), [("ghost", 1e-12), ("dynamic", 1e-3)])
@pytest.mark.slow
def test_gas_at_rest_stays_at_rest_in_a_3d_box(boundary, vmax):
    scene, p, params, search = box.build(dim=3, n=6, boundary=boundary)
    res = integrate.run(scene, p, params, t_end=0.3, search=search)
    assert max(np.abs(f["v"][f["mobile"]]).max() for f in res.frames) < vmax
    assert res.leaked == 0
