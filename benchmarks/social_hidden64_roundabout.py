"""Roundabout social policies with 64 x 64 hidden layers (issue 11: does a larger network cut social-social collisions?).

Same seed and budget as the shipped run, 100 episodes per behaviour-table row; the
summary is ``benchmarks/social_hidden64_roundabout.json``. Usage::

    python benchmarks/social_hidden64_roundabout.py   # writes /tmp/social_h64
"""
from isgmt_train.social.run import train_social
from isgmt_train.social.train import SocialTrainConfig

cfg = SocialTrainConfig(scenario="roundabout", timesteps=800_000, seed=2026, hidden=(64, 64))
p = train_social(cfg, "/tmp/social_h64", n_episodes=100)
print("wrote", p, flush=True)
