"""Mission: configuration, reward and the step-by-step mission simulator."""

from ipp3d.mission.config import MissionConfig
from ipp3d.mission.mission import Mission, StepResult, StepTiming
from ipp3d.mission.reward import Reward, RewardConfig

__all__ = ["Mission", "MissionConfig", "Reward", "RewardConfig", "StepResult", "StepTiming"]
