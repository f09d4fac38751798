"""Periodic boundaries along y in DEM (issue 26 item 4), tested as periodic x is (test_dem_periodic.py):
the cell list wraps in y, a pair across the y seam acts by minimum image as the same pair far from
any seam, contacts keep their springs across the seam and through the re-wrapping at rebuilds, and a
doubly periodic layer keeps its mass and its momentum along x and y. Also: pairs of two fixed grains
are not listed, and the case key geometry.periodic_y is checked like periodic_x."""

import numpy as np
import pytest

from granbench.dem.neighbours import brute_force_pairs, build_pairs
from granbench.dem.system import System, Wall

from test_dem_periodic import BELT  # noqa: E402 (the belt case of the x tests; pytest puts this folder on sys.path)

RHO, KN, KS = 2650.0, 4e5, 1e5
R = 0.005


def _pairs(pos, rad, act, skin, **kw):
    return set(zip(*(a.tolist() for a in build_pairs(pos, rad, act, skin, **kw)[1:3])))


def test_neighbour_list_across_the_y_seam_and_both_seams_equals_the_minimum_image_twin():
    rng = np.random.default_rng(5)
    n, L = 400, 0.2
    pos = np.column_stack([rng.uniform(0, 0.06, n), rng.uniform(0, L, n), rng.uniform(0, 0.06, n)])
    rad = rng.uniform(0.003, 0.006, n)
    act = np.ones(n, bool)
    act[::13] = False
    want = brute_force_pairs(pos, rad, act, 0.002, period_y=L)
    across = {(i, j) for i, j in want if abs(pos[i, 1] - pos[j, 1]) > L / 2}
    assert _pairs(pos, rad, act, 0.002, period_y=(0.0, L)) == want and len(across) > 10
    # both axes periodic: a square layer, pairs across either seam and across the corner
    pos2 = np.column_stack([rng.uniform(0, 0.1, n), rng.uniform(0, 0.1, n), rng.uniform(0, 0.03, n)])
    pos2[:2] = [[0.001, 0.001, 0.04], [0.099, 0.099, 0.04]]       # a pair across the corner (above the rest)
    act[:2] = True
    want2 = brute_force_pairs(pos2, rad, act, 0.002, period_x=0.1, period_y=0.1)
    corner = {(i, j) for i, j in want2 if abs(pos2[i, 0] - pos2[j, 0]) > 0.05 and abs(pos2[i, 1] - pos2[j, 1]) > 0.05}
    assert _pairs(pos2, rad, act, 0.002, period=(0.0, 0.1), period_y=(0.0, 0.1)) == want2 and (0, 1) in corner
    with pytest.raises(ValueError, match="along y holds fewer than 3 neighbour cells"):
        build_pairs(pos, rad, act, 0.002, period_y=(0.0, 0.03))


def test_pairs_of_two_fixed_grains_are_not_listed():
    rng = np.random.default_rng(6)
    n = 300
    pos = rng.uniform(0, 0.08, (n, 3))
    rad = np.full(n, 0.004)
    act = np.ones(n, bool)
    fixed = rng.uniform(size=n) < 0.4
    got = _pairs(pos, rad, act, 0.002, exclude=fixed)
    want = {(i, j) for i, j in brute_force_pairs(pos, rad, act, 0.002) if not (fixed[i] and fixed[j])}
    assert got == want and any(fixed[i] or fixed[j] for i, j in got)
    pstart, pi, pj, gstart, gidx = build_pairs(pos, rad, act, 0.002, exclude=fixed)
    assert pstart[-1] == len(pi) and (np.diff(pstart) == np.bincount(pi, minlength=n)).all()
    assert gstart[-1] == 2 * len(pi)


def _pair(y0, L):
    """As test_dem_periodic._pair with x and y swapped: two grains side by side along x between
    frictionless walls x- and x+ on a frictionless base, the second sliding past the first along
    +y, both drifting along +y at about 0.3 m/s; periodic along y over [0, L)."""
    d = 1e-5
    pos = np.array([[0.0, y0, R], [2 * R - d, y0, R]])
    vel = np.array([[0.0, 0.3, 0.0], [0.0, 0.35, 0.0]])
    walls = [Wall("base", (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0), Wall("x-", (-R + d, 0, 0), (1, 0, 0), 0.0),
             Wall("x+", (3 * R - 2 * d, 0, 0), (-1, 0, 0), 0.0)]
    return System(pos, np.full(2, R), density=RHO, kn=KN, ks=KS, beta=0.0, mu=0.5, walls=walls,
                  gravity=(0, 0, -9.81), dt=2e-6, skin=0.5 * R, vel=vel, periodic_y=(0.0, L), nchunk=1,
                  lock_rotation=True)


def test_contact_and_its_spring_survive_the_y_seam():
    """The same sliding pair across the y seam and far from it: positions (mod L), velocities and the
    tangential spring agree step by step to round-off (bounds as in test_dem_periodic)."""
    L = 0.1
    a = _pair(L - 0.003, L)                   # crosses y = L after about 0.01 s (5 000 steps)
    b = _pair(5.0, 10.0)
    crossed = False
    for _ in range(10):
        a.step(800)
        b.step(800)
        crossed |= bool((a.state.pos[:, 1] < 0.5 * L).any())
        np.testing.assert_allclose(np.mod(a.state.pos[:, 1] - (L - 0.003), L), np.mod(b.state.pos[:, 1] - 5.0, L),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.state.pos[:, [0, 2]], b.state.pos[:, [0, 2]], rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.state.vel, b.state.vel, rtol=0, atol=6e-5)
        assert a.state.hist.shape == b.state.hist.shape == (1, 3)
        np.testing.assert_allclose(a.state.hist, b.state.hist, rtol=0, atol=2e-11)
    assert crossed and a.scalars["rebuilds"] > 2
    assert np.abs(a.state.hist).max() > 1e-7
    assert (a.state.pos[:, 1] >= -0.5 * a.skin).all() and (a.state.pos[:, 1] < L + 0.5 * a.skin).all()


def test_a_doubly_periodic_layer_keeps_its_mass_and_its_momentum_along_x_and_y():
    """A gas of 150 grains over a frictionless base, periodic along x and y, with a domain box (bounds)
    whose x and y limits the grains cross all the time: none is removed, no mass is lost, and the x and
    y momenta stay at their start to round-off (pair forces come in equal and opposite pairs across
    both seams; the base pushes along z only)."""
    rng = np.random.default_rng(3)
    n, L = 150, 0.1
    g = []
    while len(g) < n:
        p = np.array([rng.uniform(0, L), rng.uniform(0, L), rng.uniform(0.006, 0.05)])
        if all(np.linalg.norm((p - q) - L * np.round((p - q) / L) * np.array([1, 1, 0])) > 2.1 * R for q in g):
            g.append(p)
    s = System(np.array(g), np.full(n, R), density=RHO, kn=KN, ks=KS, beta=0.3, mu=0.5,
               walls=[Wall("base", (0, 0, 0), (0, 0, 1), 0.0)], gravity=(0, 0, -9.81), dt=5e-6, skin=0.5 * R,
               vel=rng.normal(0, 0.3, (n, 3)), periodic_x=(0.0, L), periodic_y=(0.0, L),
               bounds=((0.0, 0.0, -0.01), (L, L, 1.0)))
    m = s.state.mass
    p0 = (m[:, None] * s.state.vel).sum(axis=0)[:2]
    mass0 = s.active_mass()
    unwrapped = s.state.pos[:, :2].copy()
    for _ in range(10):
        before = s.state.pos[:, :2].copy()
        s.step(1000)
        unwrapped += np.mod(s.state.pos[:, :2] - before + L / 2, L) - L / 2
        p = (m[:, None] * s.state.vel).sum(axis=0)[:2]
        np.testing.assert_allclose(p, p0, rtol=0, atol=1e-12)
    assert s.state.active.all() and s.scalars["lost_mass"] == 0.0 and s.active_mass() == mass0
    crossed = ((unwrapped < 0) | (unwrapped >= L)).sum(axis=0)
    assert s.scalars["rebuilds"] > 5 and (crossed > 5).all(), crossed
    assert (s.state.pos[:, :2] >= -0.5 * s.skin).all() and (s.state.pos[:, :2] < L + 0.5 * s.skin).all()


def _layer(x=True):
    """test_dem_periodic's belt case without its front and rear walls, periodic along y (and x)."""
    text = BELT.replace("periodic_x = true", "periodic_x = true\nperiodic_y = true" if x else "periodic_y = true")
    front = text.index('[[bodies]]\nname = "front"')
    return text[:front] + text[text.index("[material]"):]


@pytest.mark.parametrize("text, key, words", [
    (BELT.replace("periodic_x = true", "periodic_x = true\nperiodic_y = true"), "bodies[1]",
     "geometry.periodic_y needs every body to be a plane whose normal has no y component"),
    (_layer(x=False).replace('solvers = ["dem"]', 'solvers = ["dem", "mpm"]').replace(
        'release = "gate"', 'release = "gate"\nmpm_stress = "geostatic"')
     + ("\n[continuum]\nyoungs_modulus_Pa = 2.0e5\npoisson_ratio = 0.3\nfriction_angle_deg = 24.0\n"
        "dilatancy_angle_deg = 0.0\ncohesion_Pa = 0.0\n"), "geometry.periodic_y", "no periodic boundaries"),
    (_layer().replace("domain_hi_m = [0.04, 0.02, 0.05]", "domain_hi_m = [0.04, 0.01, 0.05]").replace(
        "lattice_hi_m = [0.04, 0.0195,", "lattice_hi_m = [0.04, 0.0095,"), "geometry.domain_hi_m",
     "the periodic length along y"),
])
def test_periodic_y_case_errors_name_the_key(write_case, text, key, words):
    from granbench.cases import load_case
    from granbench.cases.loader import CaseError
    with pytest.raises(CaseError) as e:
        load_case(str(write_case(text, "bad.toml")))
    assert key in str(e.value) and words in str(e.value), str(e.value)


def test_a_doubly_periodic_case_loads_and_a_chute_cannot_be_periodic_in_y(write_case):
    from granbench.cases import load_case
    from granbench.cases.loader import CaseError
    from granbench.dem.solver import periodic_x
    case = load_case(str(write_case(_layer(), "layer.toml")))
    assert periodic_x(case) == (0.0, 0.04) and periodic_x(case, 1) == (0.0, 0.02)
    with pytest.raises(CaseError, match="geometry.periodic_y.*bodies"):
        load_case("chute_40:small", ["geometry.periodic_y=true"])
