"""The incremental GP and its simulated futures (FantasyGP) against a dense reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipp3d.belief import FantasyGP, GPConfig, IncrementalGP, embed_actions, information_gain
from ipp3d.belief.gp import matern, matern_scalar
from ipp3d.errors import ConfigError


def _embed(actions: np.ndarray, s: float) -> np.ndarray:
    a = np.asarray(actions, float).reshape(-1, 4)
    return np.column_stack([a[:, :3], s * np.cos(a[:, 3]), s * np.sin(a[:, 3])])


def _matern(xa: np.ndarray, xb: np.ndarray, cfg: GPConfig) -> np.ndarray:
    r = np.sqrt(((xa[:, None, :] - xb[None, :, :]) ** 2).sum(-1)) / cfg.length_scale
    if cfg.nu == 0.5:
        f = np.exp(-r)
    elif cfg.nu == 1.5:
        f = (1 + math.sqrt(3) * r) * np.exp(-math.sqrt(3) * r)
    else:
        f = (1 + math.sqrt(5) * r + 5 * r**2 / 3) * np.exp(-math.sqrt(5) * r)
    return cfg.prior_var * f


def _dense(cfg: GPConfig, x: np.ndarray, y: np.ndarray, q: np.ndarray):
    """Posterior mean and variance by a direct solve with K + noise I."""
    ex, eq = _embed(x, cfg.yaw_scale), _embed(q, cfg.yaw_scale)
    k = _matern(ex, ex, cfg) + cfg.noise_var * np.eye(len(ex))
    ks = _matern(ex, eq, cfg)
    mean = ks.T @ np.linalg.solve(k, y)
    var = cfg.prior_var - np.einsum("ij,ij->j", ks, np.linalg.solve(k, ks))
    return mean, var


def _actions(rng: np.random.Generator, n: int) -> np.ndarray:
    a = np.empty((n, 4))
    a[:, :3] = rng.random((n, 3))
    a[:, 3] = rng.choice([0.0, math.pi / 2, math.pi, 3 * math.pi / 2], size=n)
    a[n // 2 :, 3] = rng.uniform(0, 2 * math.pi, size=n - n // 2)
    return a


@pytest.mark.parametrize("nu", [0.5, 1.5, 2.5])
@pytest.mark.parametrize(
    "cfg_kwargs",
    [
        {"initial_capacity": 8},
        {"initial_capacity": 3, "length_scale": 0.3, "prior_var": 2.0, "noise_var": 1e-2},
    ],
)
def test_incremental_matches_dense(nu, cfg_kwargs):
    cfg = GPConfig(nu=nu, **cfg_kwargs)
    rng = np.random.default_rng(int(nu * 10))
    gp = IncrementalGP(cfg)
    query = _actions(rng, 30)
    xs, ys = np.zeros((0, 4)), np.zeros(0)
    for size in [1, 5, 1, 17, 3, 40, 1]:
        x = _actions(rng, size)
        y = rng.random(size) * 0.8
        gp.add(x, y)
        xs, ys = np.vstack([xs, x]), np.concatenate([ys, y])
        assert gp.n == len(xs)
        np.testing.assert_allclose(gp.train_x, _embed(xs, cfg.yaw_scale), atol=1e-15)
        np.testing.assert_array_equal(gp.train_y, ys)
        mean, var = gp.predict(query)
        ref_mean, ref_var = _dense(cfg, xs, ys, query)
        np.testing.assert_allclose(mean, ref_mean, atol=1e-7, rtol=1e-6)
        np.testing.assert_allclose(var, ref_var, atol=1e-8, rtol=1e-6)
        np.testing.assert_allclose(gp.predict_var(query), var)
        # at the training inputs too
        mean_t, var_t = gp.predict(xs)
        ref_mean_t, ref_var_t = _dense(cfg, xs, ys, xs)
        np.testing.assert_allclose(mean_t, ref_mean_t, atol=1e-7, rtol=1e-6)
        np.testing.assert_allclose(var_t, ref_var_t, atol=1e-8, rtol=1e-6)
    assert gp.n == 68 > cfg.initial_capacity


def test_kernel_matches_formula():
    rng = np.random.default_rng(1)
    for nu in (0.5, 1.5, 2.5):
        cfg = GPConfig(nu=nu, length_scale=0.7, prior_var=1.3)
        gp = IncrementalGP(cfg)
        a, b = _embed(_actions(rng, 6), cfg.yaw_scale), _embed(_actions(rng, 4), cfg.yaw_scale)
        np.testing.assert_allclose(gp.kernel(a, b), _matern(a, b, cfg), rtol=1e-12)
        np.testing.assert_allclose(np.diag(gp.kernel(a, a)), 1.3)


def test_nu_changes_the_kernel():
    x = _embed(np.array([[0.0, 0, 0, 0]]), 1.0)
    y = _embed(np.array([[0.2, 0, 0, 0]]), 1.0)
    values = {nu: float(IncrementalGP(GPConfig(nu=nu)).kernel(x, y)[0, 0]) for nu in (0.5, 1.5)}
    assert values[0.5] == pytest.approx(math.exp(-0.4))
    assert values[1.5] == pytest.approx((1 + math.sqrt(3) * 0.4) * math.exp(-math.sqrt(3) * 0.4))


def test_embedding():
    s = 1 / math.sqrt(2)
    e = embed_actions(np.array([[0.1, 0.2, 0.3, math.pi / 2]]), s)
    np.testing.assert_allclose(e, [[0.1, 0.2, 0.3, 0.0, s]], atol=1e-15)
    # the default scale puts a quarter turn one unit apart
    gp = IncrementalGP()
    q = embed_actions(np.array([[0.5, 0.5, 0.5, 0.0], [0.5, 0.5, 0.5, math.pi / 2]]), s)
    assert np.linalg.norm(q[0] - q[1]) == pytest.approx(1.0)
    assert gp.config.yaw_scale == pytest.approx(s)


def test_yaw_is_circular():
    gp = IncrementalGP()
    p = (0.3, 0.4, 0.5)
    e = embed_actions(
        np.array([[*p, 0.0], [*p, math.pi / 2], [*p, math.pi], [*p, 3 * math.pi / 2]]),
        gp.config.yaw_scale,
    )
    k = gp.kernel(e[:1], e)[0]
    assert k[3] == pytest.approx(k[1], rel=1e-12)  # 0 and 3pi/2 are neighbours
    assert k[2] < k[1]  # the opposite yaw is the farthest
    assert k[1] == pytest.approx(math.exp(-1.0 / gp.config.length_scale))

    gp.add(np.array([[*p, 0.0]]), np.array([0.7]))
    (m0, m2pi, m_neg), (v0, v2pi, v_neg2) = gp.predict(
        np.array([[*p, 0.0], [*p, 2 * math.pi], [*p, -2 * math.pi]])
    )
    assert m2pi == pytest.approx(m0, abs=1e-12)
    assert v2pi == pytest.approx(v0, abs=1e-12)
    assert m_neg == pytest.approx(m0, abs=1e-12)
    assert v_neg2 == pytest.approx(v0, abs=1e-12)
    m, v = gp.predict(np.array([[*p, math.pi / 2], [*p, 3 * math.pi / 2], [*p, -math.pi / 2]]))
    assert m[0] == pytest.approx(m[1], rel=1e-12)
    assert m[2] == pytest.approx(m[1], rel=1e-12)
    assert v[0] == pytest.approx(v[1], rel=1e-12)


def test_prior_when_empty():
    gp = IncrementalGP(GPConfig(prior_var=2.5))
    mean, var = gp.predict(np.array([[0.1, 0.2, 0.3, 0.0], [0.9, 0.9, 0.9, 1.0]]))
    np.testing.assert_array_equal(mean, [0.0, 0.0])
    np.testing.assert_array_equal(var, [2.5, 2.5])
    assert gp.n == 0
    assert gp.train_x.shape == (0, 5)
    gp.add(np.zeros((0, 4)), np.zeros(0))  # adding nothing keeps the prior
    assert gp.n == 0
    np.testing.assert_array_equal(gp.predict_var(np.array([0.5, 0.5, 0.5, 0.0])), [2.5])


def test_variance_decreases_at_observed_point():
    cfg = GPConfig()
    gp = IncrementalGP(cfg)
    a = np.array([[0.4, 0.5, 0.6, math.pi]])
    far = np.array([[0.9, 0.1, 0.0, 0.0]])
    gp.add(a, np.array([0.3]))
    mean, var = gp.predict(a)
    # one observation: var = s2 - s2^2 / (s2 + sn2), mean = s2 y / (s2 + sn2)
    s2, sn2 = cfg.prior_var, cfg.noise_var
    assert var[0] == pytest.approx(s2 - s2**2 / (s2 + sn2), rel=1e-6)
    assert mean[0] == pytest.approx(s2 * 0.3 / (s2 + sn2), rel=1e-9)
    assert var[0] < 1e-3
    _, var_far = gp.predict(far)
    assert var[0] < var_far[0] < cfg.prior_var
    # a second observation nearby lowers the variance everywhere it correlates
    before = gp.predict_var(far)
    gp.add(np.array([[0.8, 0.2, 0.1, 0.0]]), np.array([0.1]))
    assert gp.predict_var(far)[0] < before[0]
    # repeated observations of the same action keep the factor well defined
    gp.add(np.repeat(a, 3, axis=0), np.full(3, 0.3))
    v = gp.predict_var(a)[0]
    assert 0 <= v < var[0]


def _fantasy_world(seed: int, nu: float = 0.5) -> tuple[IncrementalGP, np.ndarray, np.ndarray]:
    """A GP with real data, and its training actions and utilities."""
    rng = np.random.default_rng(seed)
    gp = IncrementalGP(GPConfig(nu=nu, initial_capacity=8))
    x, y = _actions(rng, 15), rng.random(15)
    gp.add(x, y)
    return gp, x, y


@pytest.mark.parametrize("nu", [0.5, 1.5, 2.5])
def test_fantasy_gp_matches_the_dense_posterior_after_a_branch(nu: float) -> None:
    gp, x, y = _fantasy_world(3, nu)
    cfg = gp.config
    rng = np.random.default_rng(4)
    queries = _actions(rng, 12)
    store = FantasyGP(gp, queries[0], capacity=8, max_depth=4)
    ev = store.evaluate(queries, np.zeros(queries.shape[0], dtype=np.int64))
    ref_mean, ref_var = _dense(cfg, x, y, queries)
    np.testing.assert_allclose(ev.mean, ref_mean, atol=1e-9)
    np.testing.assert_allclose(ev.var, ref_var, atol=1e-9)
    # a branch of three simulated observations, each at its predicted mean
    parent, branch = 0, [2, 5, 9]
    for k in branch:
        parent = store.add(parent, queries[k], store.evaluate(queries[k : k + 1], [parent]))
    ev = store.evaluate(queries, np.full(queries.shape[0], parent))
    fantasy_y = _dense(cfg, x, y, queries[branch])[0]
    ref_mean, ref_var = _dense(
        cfg, np.vstack([x, queries[branch]]), np.concatenate([y, fantasy_y]), queries
    )
    np.testing.assert_allclose(ev.mean, ref_mean, atol=1e-9)
    np.testing.assert_allclose(ev.var, ref_var, atol=1e-9)
    # a truncated store forgets the branch
    store.truncate(1)
    assert store.size == 1


def test_fantasy_gp_sequences_condition_each_step_on_the_earlier_ones() -> None:
    gp, x, y = _fantasy_world(6)
    cfg = gp.config
    rng = np.random.default_rng(7)
    seqs = _actions(rng, 3 * 4).reshape(3, 4, 4)
    store = FantasyGP(gp, seqs[0, 0], capacity=1 + 3 * 3, max_depth=3)
    mean, var = store.along_sequences(seqs)
    assert store.size == 1
    for p in range(3):
        for h in range(4):
            earlier = seqs[p, :h]
            fantasy_y = _dense(cfg, x, y, earlier)[0] if h else np.zeros(0)
            ref_mean, ref_var = _dense(
                cfg, np.vstack([x, earlier]), np.concatenate([y, fantasy_y]), seqs[p, h : h + 1]
            )
            assert mean[p, h] == pytest.approx(ref_mean[0], abs=1e-9)
            assert var[p, h] == pytest.approx(ref_var[0], abs=1e-9)


def test_fantasy_gp_without_data_and_its_limits() -> None:
    gp = IncrementalGP()
    store = FantasyGP(gp, np.zeros(4), capacity=2, max_depth=1)
    a = np.array([[0.5, 0.5, 0.5, 0.0]])
    ev = store.evaluate(a, [0])
    assert ev.mean[0] == 0.0
    assert ev.var[0] == gp.config.prior_var
    v = store.add(0, a[0], ev)
    with pytest.raises(IndexError, match="full"):
        store.add(v, a[0], store.evaluate(a, [v]))
    with pytest.raises(ValueError, match="non-finite"):
        store.evaluate(np.full((1, 4), np.nan), [0])


@pytest.mark.parametrize("nu", [0.5, 1.5, 2.5])
def test_compiled_kernel_is_the_same_formula(nu: float) -> None:
    r = np.linspace(0.0, 6.0, 61)
    compiled = np.array([matern_scalar(float(v), nu, 1.7) for v in r])
    np.testing.assert_allclose(compiled, matern(r, nu, 1.7), rtol=1e-14, atol=0.0)


def test_information_gain_ignores_known_views() -> None:
    gain = information_gain(np.array([0.5, 0.5, 0.0]), np.array([0.0, 1.0, 1.0]), 1.0, 1e-4, 0.02)
    assert gain[0] == 0.0
    assert gain[1] > gain[2] > 0.0


def test_copy_is_independent():
    rng = np.random.default_rng(5)
    cfg = GPConfig(initial_capacity=4)
    gp = IncrementalGP(cfg)
    x0, y0 = _actions(rng, 6), rng.random(6)
    gp.add(x0, y0)
    query = _actions(rng, 10)
    mean0, var0 = gp.predict(query)

    twin = gp.copy()
    assert twin.n == gp.n
    np.testing.assert_array_equal(twin.predict(query)[0], mean0)
    x1, y1 = _actions(rng, 100), rng.random(100)
    twin.add(x1, y1)  # grows past the copy's capacity
    assert twin.n == 106
    assert gp.n == 6
    np.testing.assert_array_equal(gp.predict(query)[0], mean0)
    np.testing.assert_array_equal(gp.predict(query)[1], var0)
    assert not np.allclose(twin.predict(query)[1], var0)
    ref_mean, ref_var = _dense(cfg, np.vstack([x0, x1]), np.concatenate([y0, y1]), query)
    np.testing.assert_allclose(twin.predict(query)[0], ref_mean, atol=1e-7, rtol=1e-6)
    np.testing.assert_allclose(twin.predict(query)[1], ref_var, atol=1e-8, rtol=1e-6)

    # and the other way round: the original's new data does not reach the copy
    twin_mean, twin_var = twin.predict(query)
    x2, y2 = _actions(rng, 3), rng.random(3)
    gp.add(x2, y2)
    np.testing.assert_array_equal(twin.predict(query)[0], twin_mean)
    np.testing.assert_array_equal(twin.predict(query)[1], twin_var)
    ref_mean, ref_var = _dense(cfg, np.vstack([x0, x2]), np.concatenate([y0, y2]), query)
    np.testing.assert_allclose(gp.predict(query)[0], ref_mean, atol=1e-7, rtol=1e-6)
    np.testing.assert_allclose(gp.predict(query)[1], ref_var, atol=1e-8, rtol=1e-6)


def test_copy_of_empty_gp():
    gp = IncrementalGP()
    twin = gp.copy()
    twin.add(np.array([[0.5, 0.5, 0.5, 0.0]]), np.array([1.0]))
    assert gp.n == 0
    assert twin.n == 1


def test_add_checks_lengths():
    gp = IncrementalGP()
    with pytest.raises(ValueError, match="2 actions but 3 utilities"):
        gp.add(np.zeros((2, 4)), np.zeros(3))
    assert gp.n == 0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"length_scale": 0.0}, "length_scale"),
        ({"length_scale": -1.0}, "length_scale"),
        ({"nu": 1.0}, "nu"),
        ({"nu": 3.5}, "nu"),
        ({"prior_var": 0.0}, "prior_var"),
        ({"noise_var": 0.0}, "noise_var"),
        ({"noise_var": -1e-4}, "noise_var"),
        ({"yaw_scale": 0.0}, "yaw_scale"),
        ({"initial_capacity": 0}, "initial_capacity"),
    ],
)
def test_gp_config_validation(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        GPConfig(**kwargs)
    with pytest.raises(ConfigError, match=field):
        GPConfig.from_dict(kwargs)


def test_gp_config_from_dict_types():
    with pytest.raises(ConfigError, match="nu"):
        GPConfig.from_dict({"nu": "half"})
    with pytest.raises(ConfigError, match="length_scale"):
        GPConfig.from_dict({"length_scale": None})
    with pytest.raises(ConfigError, match="lengthscale"):
        GPConfig.from_dict({"lengthscale": 0.5})
    assert GPConfig.from_dict({"nu": 1.5}).nu == 1.5
    assert GPConfig() == GPConfig.from_dict({})
    assert GPConfig().nu == 0.5
    assert GPConfig().length_scale == 0.5


def test_public_whitened_gives_the_posterior_covariance():
    rng = np.random.default_rng(5)
    gp = IncrementalGP()
    gp.add(rng.uniform(size=(12, 4)), rng.uniform(size=12))
    actions = rng.uniform(size=(5, 4))
    w = gp.whitened(actions)
    emb = embed_actions(actions, gp.config.yaw_scale)
    d = np.linalg.norm(emb[:, None] - emb[None], axis=-1) / gp.config.length_scale
    cov = matern(d, gp.config.nu, gp.config.prior_var) - w.T @ w
    np.testing.assert_allclose(np.diag(cov), gp.predict_var(actions), atol=1e-12)
    chol = gp.cholesky
    assert chol.shape == (12, 12)
    assert not chol.flags.writeable
