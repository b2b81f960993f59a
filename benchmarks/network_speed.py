"""Policy network cost by token kind and graph size: inference ms and training samples/s.

Why the global graph's policy has one token per position: full attention over CAtNIPP's
800 action nodes is too slow to train on a CPU. For each (tokens, nodes) setting this
times one forward pass of a single graph (deployment) and forward + backward passes on
minibatches of 64 graphs (a PPO epoch's work), with random inputs and the shipped network
size (d = 128, 1 encoder layer), on ``--threads`` torch threads. Ratios are against node
tokens on the dynamic graph's 84 nodes, measured in the same run.

    .venv/bin/python benchmarks/network_speed.py [--threads 1] [--repeats 30]
"""

from __future__ import annotations

import argparse
import time

import torch

from ipp3d.graph.features import N_NODE_FEATURES
from ipp3d.policy.network import PolicyConfig, PolicyInput, build_policy

SETTINGS = (
    ("node", 84, "dynamic graph, K = 20"),
    ("node", 804, "global graph, 200 positions"),
    ("position", 404, "global graph, 100 positions (training)"),
    ("position", 804, "global graph, 200 positions"),
)
MINIBATCH = 64
"""Samples per optimisation step (PPOConfig.minibatch)."""


def _input(n_batch: int, n_nodes: int, gen: torch.Generator, net: torch.nn.Module) -> PolicyInput:
    legal = torch.rand(n_batch, n_nodes, generator=gen) > 0.5
    legal[:, 0] = True
    h, c = net.initial_state(n_batch)  # type: ignore[operator]
    return PolicyInput(
        torch.randn(n_batch, n_nodes, N_NODE_FEATURES, generator=gen),
        torch.ones(n_batch, n_nodes, dtype=torch.bool),
        legal,
        torch.zeros(n_batch, dtype=torch.long),
        torch.full((n_batch,), 0.4),
        h,
        c,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    gen = torch.Generator().manual_seed(0)
    print(f"torch threads {args.threads}\n")
    print("| tokens | nodes | graph | inference ms | training samples/s | vs node/84 |")
    print("|---|---:|---|---:|---:|---:|")
    base = None
    for tokens, n_nodes, what in SETTINGS:
        torch.manual_seed(0)
        net = build_policy(PolicyConfig(tokens=tokens))
        one = _input(1, n_nodes, gen, net)
        with torch.no_grad():
            net(one)
            t = time.perf_counter()
            for _ in range(args.repeats):
                net(one)
        inference_ms = (time.perf_counter() - t) / args.repeats * 1000
        batch = _input(MINIBATCH, n_nodes, gen, net)
        steps = max(2, args.repeats // 10)
        t = time.perf_counter()
        for _ in range(steps):
            out = net(batch)
            loss = out.value.sum() + out.log_probs.masked_fill(~batch.legal, 0.0).sum()
            loss.backward()
        rate = MINIBATCH * steps / (time.perf_counter() - t)
        base = rate if base is None else base
        print(
            f"| {tokens} | {n_nodes} | {what} | {inference_ms:.2f} | {rate:.0f} | "
            f"{rate / base:.2f}x |",
            flush=True,
        )


if __name__ == "__main__":
    main()
