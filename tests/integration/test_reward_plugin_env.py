"""A user's reward term from a module outside exoplore reaches the env through config only."""

import torch

from exoplore.learn.training_env import make_training_env
from exoplore.rewards import keys


def test_plugin_reward_is_used_by_the_env(compose):
    cfg = compose(
        [
            "env.num_envs=2",
            "exo=none",
            "+reward.terms.mine._target_=tests.plugins.my_reward.MyTerm",
            "+reward.terms.mine.weight=0.5",
            "+reward.terms.mine.scale=3.0",
        ]
    )
    env = make_training_env(cfg)
    td = env.rollout(3, break_when_any_done=False)
    mine = td["next", "reward_terms", "mine"]
    v = td["next", *keys.FORWARD_VELOCITY]
    torch.testing.assert_close(mine, 3.0 * v)
    # The total is the weighted sum of the configured terms, the plug-in included.
    terms = td["next", "reward_terms"]
    weights = env.reward_composer.weights
    total = sum(weights[name] * terms[name] for name in weights)
    torch.testing.assert_close(td["next", "reward"].squeeze(-1), total)
