"""The learned dynamic-graph planner: attention actor-critic, PPO training, checkpoints.

Importing this package imports torch; planners and the CLI import it lazily.
"""

from ipp3d.policy.network import AttentionPolicy, PolicyConfig, PolicyInput, PolicyOutput

__all__ = ["AttentionPolicy", "PolicyConfig", "PolicyInput", "PolicyOutput"]
