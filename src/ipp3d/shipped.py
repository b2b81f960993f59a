"""The trained policies shipped inside the package (``ipp3d/models/NAME/``).

Torch-free, so that planners can name their default model and training can start from a
shipped one without importing the network code.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

POLICY_FILE = "policy.safetensors"
"""File name of a policy's weights (in a model folder, a run folder or a checkpoint)."""
SHIPPED_POLICY = "dynamic-k20-view-prior-finetune"
"""Folder name of the default policy of the ``rl`` planner under ``ipp3d/models``."""
PAPER_POLICY = "dynamic-k20"
"""The paper-faithful policy (the paper's recipe on the dynamic graph with K = 20), the
default of ``rl`` before the fine-tuned :data:`SHIPPED_POLICY` replaced it; the tables
of the paper's evidence name it explicitly."""


def shipped_policy_path(name: str = SHIPPED_POLICY) -> Path:
    """Path of a policy shipped inside the package (works from any working directory)."""
    return Path(str(resources.files("ipp3d") / "models" / name / POLICY_FILE))


def shipped_models() -> list[str]:
    """Names of the policies shipped inside the package (``ipp3d/models/NAME/``)."""
    root = resources.files("ipp3d") / "models"
    return sorted(
        entry.name for entry in root.iterdir() if entry.is_dir() and (entry / POLICY_FILE).is_file()
    )
