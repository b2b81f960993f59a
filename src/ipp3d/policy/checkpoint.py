"""Saving and loading policies and training state, atomically and with clear errors.

A training checkpoint is a folder with two files, each written through a temporary file
and a rename:

- ``policy.safetensors``: the network weights; its metadata carries the policy config,
  the format version and the step counters.
- ``trainer.pt``: optimizer, LR schedule, random-generator states and step counters,
  read back only with ``torch.load(..., weights_only=True)``.

Both carry the update counter, so a folder whose files come from different updates is
reported instead of silently mixed. The weights file alone is a deployable policy.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from ipp3d.errors import CheckpointError, ConfigError
from ipp3d.io import atomic_write_bytes
from ipp3d.policy.network import AttentionPolicy, PolicyConfig

FORMAT_VERSION = 1
"""Bumped when the checkpoint layout changes incompatibly."""
POLICY_FILE = "policy.safetensors"
TRAINER_FILE = "trainer.pt"


def save_policy(
    path: Path, policy: AttentionPolicy, counters: dict[str, int] | None = None
) -> None:
    """Write the weights and their context (config, version, counters) to ``path``."""
    meta = {
        "format_version": str(FORMAT_VERSION),
        "policy_config": json.dumps(policy.config.to_dict()),
        "counters": json.dumps(counters or {}),
    }
    tensors = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    atomic_write_bytes(path, st_save(tensors, metadata=meta))


def _read_safetensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read checkpoint ({exc.strerror})") from None
    try:
        tensors = st_load(data)
        header_len = int.from_bytes(data[:8], "little")
        header = json.loads(data[8 : 8 + header_len])
    except (SafetensorError, ValueError, UnicodeDecodeError) as exc:
        raise CheckpointError(
            f"{path}: not a valid safetensors checkpoint (corrupted?): {exc}"
        ) from None
    return tensors, dict(header.get("__metadata__") or {})


def read_policy_file(path: Path) -> tuple[dict[str, torch.Tensor], PolicyConfig, dict[str, int]]:
    """Weights, the policy config they were trained with, and the step counters."""
    tensors, meta = _read_safetensors(path)
    try:
        version = int(meta["format_version"])
        config = PolicyConfig.from_dict(json.loads(meta["policy_config"]))
        counters = json.loads(meta.get("counters", "{}"))
    except (KeyError, ValueError, ConfigError) as exc:
        raise CheckpointError(f"{path}: checkpoint metadata missing or invalid ({exc})") from None
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version}, this ipp3d reads {FORMAT_VERSION}"
        )
    return tensors, config, counters


def check_weights(policy: torch.nn.Module, tensors: dict[str, torch.Tensor], where: str) -> None:
    """CheckpointError naming the first missing, unexpected or mis-shaped tensor."""
    own = policy.state_dict()
    missing = sorted(set(own) - set(tensors))
    extra = sorted(set(tensors) - set(own))
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing[:3])}")
        if extra:
            parts.append(f"unexpected {', '.join(extra[:3])}")
        raise CheckpointError(
            f"{where}: does not match the configured network ({'; '.join(parts)})"
        )
    for key, value in own.items():
        if tuple(tensors[key].shape) != tuple(value.shape):
            raise CheckpointError(
                f"{where}: does not match the configured network: {key} has shape "
                f"{list(tensors[key].shape)} in the checkpoint, {list(value.shape)} in the network"
            )


def config_mismatch(saved: PolicyConfig, configured: PolicyConfig) -> str:
    """A message naming every field where the checkpoint's network differs."""
    have, want = saved.to_dict(), configured.to_dict()
    diffs = [
        f"{k}={have[k]!r} in the checkpoint, {want[k]!r} configured"
        for k in want
        if have[k] != want[k]
    ]
    return f"does not match the configured network: {'; '.join(diffs)}"


def load_policy(path: Path, config: PolicyConfig | None = None) -> AttentionPolicy:
    """A network built from the checkpoint's own config (or checked against ``config``)."""
    tensors, saved, _ = read_policy_file(path)
    if config is not None and config != saved:
        raise CheckpointError(f"{path}: {config_mismatch(saved, config)}")
    policy = AttentionPolicy(saved)
    check_weights(policy, tensors, str(path))
    policy.load_state_dict(tensors)
    return policy


def save_trainer_state(path: Path, state: dict[str, Any]) -> None:
    """Write the trainer state (tensors and plain Python values only) atomically."""
    buf = io.BytesIO()
    torch.save({"format_version": FORMAT_VERSION, **state}, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_trainer_state(path: Path) -> dict[str, Any]:
    """The trainer state saved by :func:`save_trainer_state` (``weights_only`` loading)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no trainer state to resume from")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise CheckpointError(f"{path}: cannot read trainer state (corrupted?): {exc}") from None
    if not isinstance(state, dict) or state.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: not a trainer state of format {FORMAT_VERSION}")
    return state
