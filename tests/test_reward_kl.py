"""Rewards (eqs. 16-17) and the KL variants (eq. 18): values, NumPy/CasADi agreement, properties."""
import casadi as ca
import numpy as np
import pytest

from ocp.kl import VARIANTS, kl_divergence, trapezoid_weights
from ocp.reward import RewardWeights, base_reward, torque_rewards, total_reward, w_zmp_cubic, zmp_reward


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
    z = rng.uniform(-0.05, 0.08, 11)
    u = rng.uniform(-9, 9, (11, 3))
    r = total_reward(s, z, u, (-0.04, 0.068), np.array([9, 9, 6.0]))
    expect = (w * zmp_reward(z, (-0.04, 0.068)) + torque_rewards(u, np.array([9, 9, 6.0])).mean(1)) / 2
    assert r == pytest.approx(expect)
    assert np.all((r > 0) & (r <= 1))
    r2 = total_reward(s, z, u, (-0.04, 0.068), np.array([9, 9, 6.0]), RewardWeights(zmp="one", halve=False))
    assert r2 == pytest.approx(zmp_reward(z, (-0.04, 0.068)) + torque_rewards(u, np.array([9, 9, 6.0])).mean(1))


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


def test_kl_bad_input():
    s = np.linspace(0, 1, 3)
    with pytest.raises(ValueError, match="KL variant 'kl2'"):
        kl_divergence(np.ones(3), np.ones(3), s, "kl2")
    with pytest.raises(ValueError, match="must be > 0"):
        kl_divergence(np.ones(3), np.array([1.0, 0.0, 1.0]), s)
