"""tpdmp.core._quaternion: closed forms, round trips and unit norm, near identity and near pi."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tpdmp.core import _quaternion as qt

# rounding of a few float64 operations on numbers of size 1: 1e-12 leaves 4 orders of margin
UNIT_TOL = 1e-12

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False)
vec4 = st.tuples(finite, finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 1e-3)
# rotation vectors up to angle pi (quaternion angle pi / 2), tiny ones included
rotvec = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
                   st.floats(-12, math.log10(math.pi)))


def unit(v):
    return qt.normalize(np.array(v))


def from_rotvec(r):
    x, y, z, lg = r
    d = np.array([x, y, z])
    n = np.linalg.norm(d)
    d = np.array([1.0, 0.0, 0.0]) if n < 1e-6 else d / n
    return d * 10.0**lg


def rotate(q, v):
    """``q v q*`` for a unit vector ``v`` (mul normalizes, so only unit vectors)."""
    return qt.mul(qt.mul(q, np.concatenate([[0.0], v])), qt.conj(q))[1:]


def test_products_of_the_basis_are_hamiltons():
    one, i, j, k = np.eye(4)
    np.testing.assert_array_equal(qt.mul(i, j), k)
    np.testing.assert_array_equal(qt.mul(j, k), i)
    np.testing.assert_array_equal(qt.mul(k, i), j)
    np.testing.assert_array_equal(qt.mul(i, i), -one)
    np.testing.assert_array_equal(qt.mul(j, i), -k)


def test_exp_is_a_rotation_about_the_axis_by_twice_the_norm():
    # 90 degrees about z: x -> y
    q = qt.exp([0.0, 0.0, math.pi / 4])
    np.testing.assert_allclose(rotate(q, np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0],
                               atol=1e-15)
    np.testing.assert_allclose(qt.error(q, qt.IDENTITY), [0.0, 0.0, math.pi / 2], atol=1e-15)
    np.testing.assert_allclose(qt.angle(q, qt.IDENTITY), math.pi / 2, atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(vec4)
@example((1.0, 0.0, 0.0, 0.0))          # identity
@example((-1.0, 0.0, 0.0, 0.0))         # -identity: log picks (pi, 0, 0)
@example((1.0, 1e-300, 0.0, 0.0))       # tiny vector part
@example((1e-300, 0.0, 1.0, 0.0))       # rotation by pi
@example((-1e-17, 0.6, 0.0, 0.8))       # just past pi, other sign
@example((-1.0, 0.0, 0.0, 2.3597324625167898e-161))  # subnormal |u|^2 (found by hypothesis)
def test_exp_of_log_is_the_quaternion_and_everything_is_unit(v):
    q = unit(v)
    back = qt.exp(qt.log(q))
    np.testing.assert_allclose(back, q, rtol=0, atol=UNIT_TOL)
    for r in (back, qt.mul(q, q), qt.conj(q), qt.canonical(q), qt.slerp(qt.IDENTITY, q, 0.3)):
        assert abs(np.linalg.norm(r) - 1.0) <= UNIT_TOL


@settings(max_examples=300, deadline=None)
@given(rotvec)
@example((0.0, 0.0, 1.0, math.log10(math.pi)))   # exactly pi
@example((0.3, -0.2, 1.0, -12.0))                 # 1e-12 rad
def test_log_of_exp_is_the_rotation_vector_up_to_pi(r):
    phi = from_rotvec(r)          # angle |phi| in (0, pi]
    q = qt.exp(phi / 2.0)
    got = qt.error(q, qt.IDENTITY)
    if np.linalg.norm(phi) < math.pi * (1 - 1e-9):
        # relative accuracy near identity: atan2(n, w) / n has no cancellation
        np.testing.assert_allclose(got, phi, rtol=1e-13, atol=1e-300)
    else:  # at pi, phi and -phi are the same rotation
        assert min(np.abs(got - phi).max(), np.abs(got + phi).max()) < 1e-12
    np.testing.assert_allclose(qt.angle(q, qt.IDENTITY), np.linalg.norm(phi), rtol=1e-13,
                               atol=1e-300)


@settings(max_examples=200, deadline=None)
@given(vec4, vec4)
def test_error_is_sign_independent_and_rotates_q_onto_p(a, b):
    p, q = unit(a), unit(b)
    e = qt.error(p, q)
    assert np.linalg.norm(e) <= math.pi + 1e-15
    for pp, qq in ((-p, q), (p, -q), (-p, -q)):
        other = qt.error(pp, qq)
        if np.linalg.norm(e) < math.pi * (1 - 1e-9):  # signs flip exactly in mul
            np.testing.assert_array_equal(other, e)
        else:  # a rotation by pi: e and -e are the same
            assert min(np.abs(other - e).max(), np.abs(other + e).max()) < 1e-12
    moved = qt.mul(qt.exp(e / 2.0), q)
    np.testing.assert_allclose(min(np.abs(moved - p).max(), np.abs(moved + p).max()), 0.0,
                               atol=1e-12)


def test_slerp_follows_the_geodesic_at_constant_rate():
    p = qt.exp([0.1, -0.2, 0.3])
    q = qt.exp([-0.4, 0.5, 0.2])
    u = np.linspace(0.0, 1.0, 11)
    path = qt.slerp(p, q, u)
    total = qt.angle(p, q)
    np.testing.assert_allclose(qt.angle(p, path), u * total, atol=1e-14)
    np.testing.assert_allclose(qt.angle(path, q), (1 - u) * total, atol=1e-14)


def test_make_continuous_and_align_only_flip_signs():
    rng = np.random.default_rng(3)
    path = qt.slerp(qt.IDENTITY, qt.exp([0.0, 1.2, 0.4]), np.linspace(0, 1, 50))
    signs = rng.choice([-1.0, 1.0], size=50)
    signs[0] = 1.0
    fixed = qt.make_continuous(path * signs[:, None])
    np.testing.assert_array_equal(fixed, path)
    ref = -path[-1]
    aligned = qt.align(fixed, ref)
    np.testing.assert_array_equal(aligned, -path)


def test_left_jacobian_gives_the_angular_velocity():
    """omega from J_l against a central difference of R(t) = Exp(phi(t)) R0 (step 1e-6: error
    O(h^2) = 1e-12 times the third derivative, plus rounding 1e-16 / h = 1e-10)."""
    R0 = qt.exp([0.3, 0.1, -0.2])
    for scale in (1e-7, 1e-3, 1.0, 3.0):
        def phi(t, scale=scale):
            return scale * np.array([np.cos(t), 0.5 * t, np.sin(2 * t) + 0.2])

        dphi = scale * np.array([-np.sin(0.4), 0.5, 2 * np.cos(0.8)])
        h = 1e-6
        qa, qb = (qt.mul(qt.exp(phi(0.4 + s) / 2.0), R0) for s in (-h, h))
        omega_fd = qt.error(qb, qa) / (2 * h)
        omega = qt.left_jacobian(phi(0.4)) @ dphi
        np.testing.assert_allclose(omega, omega_fd, atol=1e-8 * max(1.0, scale))


@settings(max_examples=200, deadline=None)
@given(rotvec, rotvec, st.tuples(finite, finite, finite))
@example((0.0, 0.0, 1.0, -12.0), (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3))  # series branch
def test_the_one_quaternion_path_equals_the_array_path(a, b, v):
    """The control loop's float path (mul1, exp1, left_jacobian_apply1) against the array
    functions: the same formulas, so equal to a few roundings (1e-15 on numbers of size <= 4)."""
    pa, pb = from_rotvec(a), from_rotvec(b)
    np.testing.assert_allclose(qt.exp1(pa), qt.exp(pa), rtol=0, atol=1e-15)
    np.testing.assert_allclose(qt.mul1(qt.exp(pa), qt.exp(pb)), qt.mul(qt.exp(pa), qt.exp(pb)),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(qt.left_jacobian_apply1(pa, v), qt.left_jacobian(pa) @ v,
                               rtol=0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(rotvec, st.tuples(finite, finite, finite))
@example((0.0, 0.0, 1.0, -12.0), (0.1, 0.2, 0.3))                  # series branch
@example((0.0, 0.0, 0.0, -4.0), (0.0, 0.0, 1.0))   # 1 - cos t cancelled here (hypothesis)
@example((0.0, 0.0, 1.0, -2.0), (0.0, 1.0, 0.0))   # the series' edge, t = 1e-2
@example((0.0, 1.0, 0.0, math.log10(math.pi)), (0.3, -0.2, 0.5))  # t = pi
def test_the_inverse_left_jacobian_inverts_it(a, v):
    """J_l (J_l^-1 v) = v; cond(J_l) <= 1 / sinc(t/2)^2 <= 2.5 up to t = pi, so 1e-14."""
    phi = from_rotvec(a)
    back = qt.left_jacobian(phi) @ np.array(qt.left_jacobian_inv_apply1(phi, v))
    np.testing.assert_allclose(back, v, rtol=0, atol=1e-14)


@settings(max_examples=100, deadline=None)
@given(vec4, st.tuples(finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_to_matrix_rotates_like_the_quaternion(a, v):
    q = unit(a)
    v = np.array(v) / np.linalg.norm(v)
    R = qt.to_matrix(q)
    np.testing.assert_allclose(R @ v, rotate(q, v), atol=1e-14)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    np.testing.assert_array_equal(qt.to_matrix(-q), R)


def test_mean_is_sign_and_order_independent():
    rng = np.random.default_rng(2)
    Q = qt.exp(rng.normal(scale=0.4, size=(5, 3)) + np.array([0.2, -0.5, 0.9]))
    m = qt.mean(Q)
    flipped = Q[::-1] * np.array([1, -1, 1, -1, -1.0])[:, None]
    assert np.abs(qt.mean(flipped) - m).max() < 1e-15
    # of two rotations: the midpoint of the shortest arc between them (closed form)
    p, q = Q[0], -Q[3]
    assert qt.angle(qt.mean(np.vstack([p, q])), qt.slerp(p, q, 0.5)) < 1e-14
    # two rotations 3.4 rad apart about z and the identity: the identity (not the short arc's
    # midpoint of the first two, which aligning on the first would give)
    two = qt.exp(np.array([[0, 0, 0.85], [0, 0, -0.85], [0, 0, 0.0]]))
    np.testing.assert_allclose(qt.mean(two), qt.IDENTITY, atol=1e-15)
