"""Reward terms (registered in ``REWARD_TERMS``) and their composition into the PPO reward.

Importing this package registers every built-in term and the ``reward`` start-up validator.
"""

from exoplore.config import GROUP_VALIDATORS
from exoplore.rewards import keys
from exoplore.rewards.arm import ArmReward
from exoplore.rewards.base import REWARD_TERMS, RewardTerm
from exoplore.rewards.compose import RewardComposer, WeightRamp, validate_reward_config
from exoplore.rewards.energy import EnergyReward
from exoplore.rewards.gait import GaitReward, HeadReward, StepReward, SwayReward, VelocityReward
from exoplore.rewards.hei import AssistReward, HEIReward, NoReward

GROUP_VALIDATORS["reward"] = validate_reward_config

__all__ = [
    "REWARD_TERMS",
    "RewardTerm",
    "RewardComposer",
    "WeightRamp",
    "keys",
    "StepReward",
    "VelocityReward",
    "HeadReward",
    "SwayReward",
    "GaitReward",
    "ArmReward",
    "EnergyReward",
    "HEIReward",
    "AssistReward",
    "NoReward",
    "validate_reward_config",
]
