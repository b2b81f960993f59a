"""The attention actor-critic: shapes, masks, permutation equivariance, config checks."""

from __future__ import annotations

import pytest
import torch

from ipp3d.errors import ConfigError
from ipp3d.graph.features import N_NODE_FEATURES
from ipp3d.policy.network import AttentionPolicy, PolicyConfig, PolicyInput

SMALL = PolicyConfig(embed_dim=32, n_heads=4, ff_dim=64)
N_NODES = 24
BATCH = 5


def random_input(
    gen: torch.Generator, batch: int = BATCH, n_nodes: int = N_NODES, d: int = 32
) -> PolicyInput:
    """Random features, random padding and random legal subsets (>= 1 legal per row)."""
    nodes = torch.randn(batch, n_nodes, N_NODE_FEATURES, generator=gen)
    n_valid = torch.randint(4, n_nodes + 1, (batch,), generator=gen)
    valid = torch.arange(n_nodes)[None, :] < n_valid[:, None]
    legal = valid & (torch.rand(batch, n_nodes, generator=gen) < 0.5)
    legal[:, 1] = True
    legal[:, 0] = False
    nodes = nodes * valid[..., None]
    current = torch.zeros(batch, dtype=torch.long)
    mu_th = torch.full((batch,), 0.4)
    h = torch.randn(batch, d, generator=gen)
    c = torch.randn(batch, d, generator=gen)
    return PolicyInput(nodes, valid, legal, current, mu_th, h, c)


@pytest.fixture
def net() -> AttentionPolicy:
    torch.manual_seed(0)
    return AttentionPolicy(SMALL)


def test_output_shapes(net: AttentionPolicy) -> None:
    out = net(random_input(torch.Generator().manual_seed(1)))
    assert out.log_probs.shape == (BATCH, N_NODES)
    assert out.value.shape == (BATCH,)
    assert out.h.shape == (BATCH, SMALL.embed_dim)
    assert out.c.shape == (BATCH, SMALL.embed_dim)
    assert torch.allclose(out.log_probs.exp().sum(-1), torch.ones(BATCH))


@pytest.mark.parametrize("seed", range(5))
def test_masked_nodes_have_probability_exactly_zero(net: AttentionPolicy, seed: int) -> None:
    x = random_input(torch.Generator().manual_seed(seed))
    probs = net(x).log_probs.exp()
    assert torch.all(probs[~x.legal] == 0.0)
    assert torch.all(probs[x.legal] > 0.0)
    assert torch.isfinite(net(x).value).all()


def test_padding_content_does_not_matter(net: AttentionPolicy) -> None:
    x = random_input(torch.Generator().manual_seed(7))
    noisy = x.nodes + 100.0 * (~x.valid)[..., None]
    a = net(x)
    b = net(x._replace(nodes=noisy))
    assert torch.allclose(a.log_probs.exp(), b.log_probs.exp(), atol=1e-6)
    assert torch.allclose(a.value, b.value, atol=1e-5)


def test_permutation_equivariance(net: AttentionPolicy) -> None:
    """Permuting the nodes (keeping the current position's node 0 first) permutes the
    probabilities and leaves value and LSTM state unchanged."""
    x = random_input(torch.Generator().manual_seed(3), batch=1)
    gen = torch.Generator().manual_seed(4)
    perm = torch.cat(
        [torch.zeros(1, dtype=torch.long), 1 + torch.randperm(N_NODES - 1, generator=gen)]
    )
    px = x._replace(nodes=x.nodes[:, perm], valid=x.valid[:, perm], legal=x.legal[:, perm])
    a, b = net(x), net(px)
    assert torch.allclose(a.log_probs.exp()[:, perm], b.log_probs.exp(), atol=1e-6)
    assert torch.allclose(a.value, b.value, atol=1e-5)
    assert torch.allclose(a.h, b.h, atol=1e-5)


def test_no_legal_node_stays_finite(net: AttentionPolicy) -> None:
    x = random_input(torch.Generator().manual_seed(5))
    x = x._replace(legal=torch.zeros_like(x.legal))
    out = net(x)
    assert torch.isfinite(out.value).all()
    assert torch.allclose(out.log_probs.exp().sum(-1), torch.ones(BATCH))


def test_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="divisible"):
        PolicyConfig(embed_dim=30, n_heads=4)
    with pytest.raises(ConfigError, match="tanh_clip"):
        PolicyConfig.from_dict({"tanh_clip": -1.0})


def _argmax_task(gen: torch.Generator, batch: int, n_pos: int, n_yaw: int) -> tuple:
    """Random graphs whose target is the legal node with the largest GP mean."""
    n = n_pos * n_yaw
    nodes = torch.rand(batch, n, N_NODE_FEATURES, generator=gen)
    legal = torch.rand(batch, n, generator=gen) < 0.8
    legal[:, :n_yaw] = False  # the current position's nodes
    target = nodes[..., 5].masked_fill(~legal, -1.0).argmax(-1)
    x = PolicyInput(
        nodes,
        torch.ones(batch, n, dtype=torch.bool),
        legal,
        torch.zeros(batch, dtype=torch.long),
        torch.full((batch,), 0.4),
        torch.zeros(batch, 32),
        torch.zeros(batch, 32),
    )
    return x, target


def test_a_positions_yaws_with_equal_features_get_equal_scores() -> None:
    """The pointer keys of a position's yaws differ only through the nodes' own features."""
    from ipp3d.policy.network import build_policy

    torch.manual_seed(0)
    net = build_policy(PolicyConfig(embed_dim=32, n_heads=2, ff_dim=64, tokens="position"))
    x, _ = _argmax_task(torch.Generator().manual_seed(0), 2, 6, 4)
    nodes = x.nodes.reshape(2, 6, 4, -1)[:, :, :1].expand(2, 6, 4, N_NODE_FEATURES)
    legal = torch.ones_like(x.legal)
    out = net(x._replace(nodes=nodes.reshape(2, 24, -1).contiguous(), legal=legal))
    per_yaw = out.log_probs.reshape(2, 6, 4)
    torch.testing.assert_close(per_yaw, per_yaw[..., :1].expand_as(per_yaw))


@pytest.mark.parametrize("tokens", ["node", "position"])
def test_both_token_kinds_learn_to_point_at_the_best_node(tokens: str) -> None:
    from ipp3d.policy.network import build_policy

    torch.manual_seed(0)
    net = build_policy(PolicyConfig(embed_dim=32, n_heads=2, ff_dim=64, tokens=tokens))
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(1)
    for _ in range(150):
        x, target = _argmax_task(gen, 32, 11, 4)
        loss = -net(x).log_probs.gather(1, target[:, None]).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    x, target = _argmax_task(gen, 256, 11, 4)
    with torch.no_grad():
        accuracy = float((net(x).log_probs.argmax(-1) == target).float().mean())
    assert accuracy > 0.5, accuracy  # chance: 1 in ~35 legal nodes
