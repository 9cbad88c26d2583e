"""Rewards (eqs. 16-17) and the KL variants (eq. 18): hand-worked values, NumPy/CasADi agreement,
properties.

The hand values below are worked in the comments from the formulas of the paper (eq. 16: f = exp(-36
(chi - mid)^2 / (2 (max - min)^2)) = exp(-18 d^2) with d = (chi - mid) / (max - min); eq. 18 and its
variants as written in ocp/kl.py's docstring), with ln 2 = 0.693147..., ln 3 = 1.098612...,
ln 5 = 1.609438...; math.exp / math.log only evaluate the worked closed forms.
"""
import math
import warnings

import casadi as ca
import numpy as np
import pytest

from ocp.kl import VARIANTS, kl_divergence, trapezoid_weights
from ocp.reward import (RewardWeights, base_reward, reward_terms, torque_rewards, total_reward, w_zmp_cubic,
                        zmp_reward)

LN2, LN3, LN5 = math.log(2), math.log(3), math.log(5)
SUPPORT = (-0.040, 0.068)          # HOAP-3's sole about the ankle [m]: width 0.108, middle 0.014
UMAX = np.array([9.0, 9.0, 6.0])   # N m


def test_base_reward_values():
    assert base_reward(0.014, -0.040, 0.068) == pytest.approx(1.0)
    assert base_reward(-0.040, -0.040, 0.068) == pytest.approx(np.exp(-4.5))
    assert base_reward(0.068, -0.040, 0.068) == pytest.approx(np.exp(-4.5))
    u = np.array([[0.0, 9.0, -6.0]])
    assert torque_rewards(u, np.array([9.0, 9.0, 6.0]))[0] == pytest.approx([1.0, np.exp(-4.5), np.exp(-4.5)])


def test_weights_and_total_reward(rng):
    s = np.linspace(0, 1, 11)
    w = w_zmp_cubic(s)
    assert w[0] == 0 and w[-1] == 1 and np.all(np.diff(w) > 0)
    assert np.gradient(w_zmp_cubic(np.linspace(0, 1, 10001)), 1e-4)[[0, -1]] == pytest.approx([0, 0], abs=1e-3)
    # (the values of eq. 17: test_total_reward_hand_values) r in (0, 1] for any ZMP and torques
    z = rng.uniform(-0.05, 0.08, 11)
    u = rng.uniform(-9, 9, (11, 3))
    r = total_reward(s, z, u, (-0.04, 0.068), np.array([9, 9, 6.0]))
    assert np.all((r > 0) & (r <= 1))
    r2 = total_reward(s, z, u, (-0.04, 0.068), np.array([9, 9, 6.0]), RewardWeights(zmp="one", halve=False))
    assert np.all((r2 > 0) & (r2 <= 2)) and np.all(r2 >= 2 * r - 1e-15)


def test_numpy_and_casadi_rewards_agree(rng):
    s = np.linspace(0, 1, 7)
    z = rng.uniform(-0.05, 0.08, 7)
    u = rng.uniform(-9, 9, (7, 3))
    umax = np.array([9, 9, 6.0])
    r_np = total_reward(s, z, u, (-0.04, 0.068), umax)
    r_ca = total_reward(ca.DM(s).T, ca.DM(z).T, ca.DM(u.T), (-0.04, 0.068), umax)
    assert np.asarray(r_ca).ravel() == pytest.approx(r_np, rel=1e-14)


@pytest.mark.parametrize("variant", VARIANTS)
def test_kl_numpy_equals_casadi(variant, rng):
    s = np.linspace(0, 1, 31)
    p, q = rng.uniform(0.05, 1, 31), rng.uniform(0.05, 1, 31)
    assert float(kl_divergence(ca.DM(p), ca.DM(q), s, variant)) == pytest.approx(kl_divergence(p, q, s, variant))


def test_kl_properties(rng):
    s = np.linspace(0, 1, 201)
    for _ in range(100):
        p, q = rng.uniform(0.01, 1, 201), rng.uniform(0.01, 1, 201)
        assert kl_divergence(p, q, s, "generalised") > 0
        assert kl_divergence(p, q, s, "normalised") > 0
        assert kl_divergence(p, p, s, "generalised") == pytest.approx(0, abs=1e-15)
        assert kl_divergence(p, p, s, "normalised") == pytest.approx(0, abs=1e-15)
        # normalised is blind to scale; generalised is not
        assert kl_divergence(p, 0.5 * p, s, "normalised") == pytest.approx(0, abs=1e-12)
        assert kl_divergence(p, 0.5 * p, s, "generalised") > 0.01
    # the literal formula keeps falling as the robot's reward rises past the target: not imitation
    p = np.full(201, 0.4)
    vals = [kl_divergence(p, np.full(201, c), s, "literal") for c in (0.4, 0.7, 1.0)]
    assert vals[0] == pytest.approx(0) and vals[2] < vals[1] < 0


def test_kl_integral_is_mesh_independent():
    def prof(s, a):
        return 0.3 + 0.5 * s**2 * a + 0.05 * np.sin(6 * s)
    vals = [kl_divergence(prof(s, 1.0), prof(s, 0.8), s) for s in (np.linspace(0, 1, 51), np.linspace(0, 1, 2001))]
    assert vals[0] == pytest.approx(vals[1], rel=1e-3)
    assert trapezoid_weights(np.linspace(0, 1, 11)).sum() == pytest.approx(1.0)


# --- hand-worked values ---------------------------------------------------------------------------

def test_trapezoid_weights_by_hand():
    # w_k = (h_{k-1} + h_k) / 2 with the end intervals counted once
    assert trapezoid_weights([0.0, 1.0]) == pytest.approx([0.5, 0.5], abs=1e-15)          # K = 2 is enough
    assert trapezoid_weights([0.0, 0.25, 1.0]) == pytest.approx([0.125, 0.5, 0.375], abs=1e-15)
    assert trapezoid_weights(np.array([0, 1, 2])) == pytest.approx([0.5, 1.0, 0.5], abs=1e-15)  # integer s
    for bad in ([0.0], [[0.0, 1.0], [0.0, 1.0]], [0.0, 0.5, 0.5, 1.0], [1.0, 0.5, 0.0], [0.0, np.nan, 1.0]):
        with pytest.raises(ValueError, match=r"^trapezoid_weights needs increasing samples s \(K >= 2\)$"):
            trapezoid_weights(bad)


# s = (0, 1/2, 1): trapezoid weights (1/4, 1/2, 1/4); p = (1/2, 1, 1/2), q = (1, 1/2, 1/2)
S3 = np.array([0.0, 0.5, 1.0])
P3 = np.array([0.5, 1.0, 0.5])
Q3 = np.array([1.0, 0.5, 0.5])
# literal  D(p||q) = 1/4 * 1/2 ln(1/2) + 1/2 * 1 ln 2 + 1/4 * 1/2 ln 1 = (1/2 - 1/8) ln 2 = 3/8 ln 2
#          D(q||p) = 1/4 * 1 ln 2 + 1/2 * 1/2 ln(1/2) + 0 = 0
# generalised adds int (q - p) ds = 1/4 (1/2) + 1/2 (-1/2) + 0 = -1/8:  D(p||q) = 3/8 ln 2 - 1/8;
#          D(q||p) = 0 + int (p - q) ds = +1/8
# normalised: int p = 1/8 + 1/2 + 1/8 = 3/4, int q = 1/4 + 1/4 + 1/8 = 5/8, p~ = (2/3, 4/3, 2/3),
#          q~ = (8/5, 4/5, 4/5), p~/q~ = (5/12, 5/3, 5/6):
#          D(p||q) = 1/6 ln(5/12) + 2/3 ln(5/3) + 1/6 ln(5/6) = ln 5 - 1/2 ln 2 - ln 3   (the ln 2 and
#          ln 3 terms: 1/6 (2 ln 2 + ln 3) + 2/3 ln 3 + 1/6 (ln 2 + ln 3))
#          D(q||p) = 1/4 8/5 ln(12/5) + 1/2 4/5 ln(3/5) + 1/4 4/5 ln(6/5)
#                  = 2/5 ln(36/25) + 1/5 ln(6/5) = ln(6/5)
KL_HAND = {  # variant: (D(p||q), D(q||p))
    "literal": (3 / 8 * LN2, 0.0),                         # 0.259930..., 0
    "generalised": (3 / 8 * LN2 - 1 / 8, 1 / 8),           # 0.134930..., 0.125
    "normalised": (LN5 - LN2 / 2 - LN3, LN2 + LN3 - LN5),  # 0.164252..., 0.182322...
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_kl_hand_values_and_asymmetry(variant):
    pq, qp = KL_HAND[variant]
    got = kl_divergence(P3, Q3, S3, variant)
    assert isinstance(got, float)
    assert got == pytest.approx(pq, rel=1e-14, abs=1e-15)
    assert kl_divergence(Q3, P3, S3, variant) == pytest.approx(qp, rel=1e-14, abs=1e-15)
    assert abs(pq - qp) > 0.005       # the pair tells D(p||q) from D(q||p) for every variant
    # the same on a list and in single precision: computed in double precision from the given values
    assert kl_divergence(list(P3), list(Q3), list(S3), variant) == pytest.approx(pq, rel=1e-14, abs=1e-15)
    p32, q32 = np.float32([0.3, 0.7, 0.1]), np.float32([0.6, 0.2, 0.9])
    assert kl_divergence(p32, q32, S3, variant) == pytest.approx(
        kl_divergence(p32.astype(float), q32.astype(float), S3, variant), rel=1e-15, abs=1e-16)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.filterwarnings("error::FutureWarning")      # NumPy functions on CasADi values (casadi #2959)
def test_kl_casadi_forms_hand_values(variant):
    pq, qp = KL_HAND[variant]
    dm = kl_divergence(ca.DM(P3), ca.DM(Q3), S3, variant)
    assert isinstance(dm, ca.DM) and float(dm) == pytest.approx(pq, rel=1e-14, abs=1e-15)
    # symbolic robot reward q against a NumPy target p (as in the OCP), and the other way round
    x = ca.SX.sym("x", 3)
    f_q = ca.Function("f", [x], [kl_divergence(P3, x, S3, variant)])
    f_p = ca.Function("f", [x], [kl_divergence(x, P3, S3, variant)])
    assert float(f_q(Q3)) == pytest.approx(pq, rel=1e-14, abs=1e-15)
    assert float(f_p(Q3)) == pytest.approx(qp, rel=1e-14, abs=1e-15)
    # a row vector is the same profile
    assert float(kl_divergence(ca.DM(P3).T, ca.DM(Q3).T, S3, variant)) == pytest.approx(pq, rel=1e-14, abs=1e-15)


def test_kl_two_points_non_uniform_mesh():
    # s = (0, 1/4, 1): weights (1/8, 1/2, 3/8); p = (1, 1, 1), q = (2, 1/2, 1)
    # literal = 1/8 ln(1/2) + 1/2 ln 2 + 0 = 3/8 ln 2; generalised adds 1/8 (1) + 1/2 (-1/2) + 0 = -1/8
    s, p, q = [0.0, 0.25, 1.0], np.ones(3), np.array([2.0, 0.5, 1.0])
    assert kl_divergence(p, q, s, "literal") == pytest.approx(3 / 8 * LN2, rel=1e-14)
    assert kl_divergence(p, q, s, "generalised") == pytest.approx(3 / 8 * LN2 - 1 / 8, rel=1e-14)
    # K = 2, s = (0, 1): weights (1/2, 1/2); p = (1, 1), q = (2, 1/2): literal = 1/2 (ln 1/2 + ln 2) = 0,
    # generalised = 0 + 1/2 (1 - 1/2) = 1/4; swapped: 1/2 (2 ln 2 + 1/2 ln 1/2) + 1/2 (-1 + 1/2) = 3/4 ln 2 - 1/4
    assert kl_divergence([1.0, 1.0], [2.0, 0.5], [0.0, 1.0], "literal") == pytest.approx(0.0, abs=1e-16)
    assert kl_divergence([1.0, 1.0], [2.0, 0.5], [0.0, 1.0], "generalised") == pytest.approx(0.25, rel=1e-14)
    assert kl_divergence([2.0, 0.5], [1.0, 1.0], [0.0, 1.0], "generalised") == pytest.approx(0.75 * LN2 - 0.25,
                                                                                           rel=1e-14)


def test_kl_bad_input_names_the_fault():
    s = np.linspace(0, 1, 3)
    with pytest.raises(ValueError, match=r"^KL variant 'kl2': choose one of literal, normalised, generalised$"):
        kl_divergence(np.ones(3), np.ones(3), s, "kl2")
    for p, q in ((np.array([1.0, 0.0, 1.0]), np.ones(3)), (np.array([1.0, -0.5, 1.0]), np.ones(3)),
                 (np.ones(3), np.array([1.0, 0.0, 1.0])), (np.array([1.0, np.nan, 1.0]), np.ones(3)),
                 (np.ones(3), np.array([np.nan, 1.0, 1.0])), (np.ones(3), np.array([1.0, np.inf, 1.0])),
                 (np.array([np.inf, 1.0, 1.0]), np.ones(3))):
        with pytest.raises(ValueError, match=r"^reward profiles must be finite and > 0 for the KL divergence$"):
            kl_divergence(p, q, s)
    for p, q, ss in ((np.ones(3), np.ones(3), np.linspace(0, 1, 4)), (np.ones(3), np.ones(4), s),
                     (np.ones(4), np.ones(3), s)):
        with pytest.raises(ValueError, match=r"^profiles p \(\d,\), q \(\d,\) and samples s \(\d,\) must match$"):
            kl_divergence(p, q, ss)


def test_base_reward_hand_values():
    # f = exp(-18 d^2), d = (chi - mid) / (max - min): d = 0 -> 1; d = 1/4 -> exp(-18/16) = exp(-1.125)
    # = 0.324652...; d = -1/8 -> exp(-18/64) = exp(-0.28125) = 0.754840...; d = 1/2 (a limit) -> exp(-4.5)
    # = 0.011109...; d = 1 (half a width outside) -> exp(-18) = 1.523e-8
    lo, hi = SUPPORT
    x = np.array([0.014, 0.041, 0.0005, -0.040, 0.068, 0.122])
    expect = np.exp([0.0, -1.125, -0.28125, -4.5, -4.5, -18.0])
    assert base_reward(x, lo, hi) == pytest.approx(expect, rel=1e-12)
    assert zmp_reward(x, SUPPORT) == pytest.approx(expect, rel=1e-12)
    # torques over [-u_max, u_max] (middle 0, width 2 u_max): u = (4.5, -2.25, 0) with u_max = (9, 9, 6)
    # -> d = (1/4, -1/8, 0)
    u = np.array([4.5, -2.25, 0.0])
    r3 = np.exp([-1.125, -0.28125, 0.0])
    assert torque_rewards(u, UMAX) == pytest.approx(r3, rel=1e-12)
    assert torque_rewards(np.tile(u, (2, 4, 1)), UMAX) == pytest.approx(np.tile(r3, (2, 4, 1)), rel=1e-12)
    # single precision limits are used at double precision (u_max = 0.1f: (2 u_max)^2 not rounded to float)
    u32, m32 = np.float32([[0.02, -0.05, 0.07]]), np.float32([0.1, 0.1, 0.1])
    assert torque_rewards(u32, m32) == pytest.approx(torque_rewards(u32.astype(float), m32.astype(float)),
                                                     rel=1e-15)


def test_w_zmp_cubic_hand_values():
    # 3 s^2 - 2 s^3 with T = 3 s: t = 0, T/4, T/2, T -> s = 0, 1/4, 1/2, 1 -> 0, 3/16 - 2/64 = 5/32, 3/4 - 1/4 = 1/2, 1
    T = 3.0
    s = np.array([0.0, T / 4, T / 2, T]) / T
    assert w_zmp_cubic(s) == pytest.approx([0.0, 5 / 32, 0.5, 1.0], abs=1e-15)
    assert RewardWeights().w_zmp(s) == pytest.approx([0.0, 5 / 32, 0.5, 1.0], abs=1e-15)
    assert RewardWeights(zmp="one").w_zmp(s) == pytest.approx(np.ones(4), abs=0)
    with pytest.raises(ValueError, match=r"^reward weights: zmp = 'two'; use 'cubic' or 'one'$"):
        RewardWeights(zmp="two").w_zmp(s)


# s = (0, 1/2, 1); ZMP at d = 1/4, 0, -1/2 of the sole -> r_zmp = (exp(-1.125), 1, exp(-4.5)); torques
# u = (4.5, -2.25, 0) at every sample -> mean torque reward m = (exp(-1.125) + exp(-0.28125) + 1) / 3
# = (0.324652 + 0.754840 + 1) / 3 = 0.693164...; w_zmp = (0, 1/2, 1)
_RZ = np.exp([-1.125, 0.0, -4.5])
_M = (math.exp(-1.125) + math.exp(-0.28125) + 1.0) / 3


def test_total_reward_hand_values():
    z = np.array([0.041, 0.014, -0.040])
    u = np.tile([4.5, -2.25, 0.0], (3, 1))
    # eq. 17, journal weights, halved: r = (w_zmp r_zmp + m) / 2
    expect = np.array([(0 * _RZ[0] + _M) / 2, (0.5 * _RZ[1] + _M) / 2, (1 * _RZ[2] + _M) / 2])
    assert expect == pytest.approx([0.346582, 0.596582, 0.352137], abs=1e-6)     # the worked numbers
    assert total_reward(S3, z, u, SUPPORT, UMAX) == pytest.approx(expect, rel=1e-12)
    # the paper's eq. 17 as printed: w_zmp = 1, no halving: r = r_zmp + m
    assert total_reward(S3, z, u, SUPPORT, UMAX, RewardWeights(zmp="one", halve=False)) == pytest.approx(
        _RZ + _M, rel=1e-12)
    rz, m = reward_terms(S3, z, u, SUPPORT, UMAX)
    assert rz == pytest.approx(_RZ, rel=1e-12) and m == pytest.approx(np.full(3, _M), rel=1e-12)
    # a batch of two profiles (..., K, 3): one mean per sample, over the joints
    rz2, m2 = reward_terms(S3, np.tile(z, (2, 1)), np.tile(u, (2, 1, 1)), SUPPORT, UMAX)
    assert m2.shape == (2, 3) and m2 == pytest.approx(np.full((2, 3), _M), rel=1e-12)


def test_total_reward_casadi_hand_values():
    z = np.array([0.041, 0.014, -0.040])
    u = np.tile([4.5, -2.25, 0.0], (3, 1))
    expect = (np.array([0.0, 0.5, 1.0]) * _RZ + _M) / 2
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)      # no NumPy function on a CasADi value (#2959)
        r = total_reward(ca.DM(S3).T, ca.DM(z).T, ca.DM(u.T), SUPPORT, UMAX)
        assert isinstance(r, ca.DM) and np.asarray(r).ravel() == pytest.approx(expect, rel=1e-12)
        zs, us, ss = ca.SX.sym("z", 1, 3), ca.SX.sym("u", 3, 3), ca.SX.sym("s", 1, 3)
        expr = total_reward(ss, zs, us, SUPPORT, UMAX)
        assert isinstance(expr, ca.SX)
        f = ca.Function("r", [ss, zs, us], [expr])
        assert np.asarray(f(S3, z, u.T)).ravel() == pytest.approx(expect, rel=1e-12)


def test_kl_integrand_is_the_separable_variants_pointwise_term():
    from ocp.kl import kl_integrand
    p, q = np.array([0.2, 0.5]), np.array([0.4, 0.5])
    # hand-computed: p log(p / q) (literal); p log(p / q) - p + q (generalised)
    assert kl_integrand(p, q, "literal") == pytest.approx([0.2 * np.log(0.5), 0.0], abs=1e-15)
    assert kl_integrand(p, q, "generalised") == pytest.approx([0.2 * np.log(0.5) + 0.2, 0.0], abs=1e-15)
    with pytest.raises(ValueError, match=r"^KL variant 'normalised' is not an integral of a pointwise function: "
                                         r"use one of literal, generalised$"):
        kl_integrand(p, q, "normalised")
