"""The learned social stage: guiding policies per β̄ and the β-conditioned meta-policy (issue 11).

Modules: :mod:`~isgmt_train.social.networks` (torch MLPs), :mod:`~isgmt_train.social.ppo`
(batched PPO over the multi-agent view with presence masks), :mod:`~isgmt_train.social.guides`
(the nine guiding policies), :mod:`~isgmt_train.social.meta` (the meta-policy with the
guide KL of paper eq. 3), :mod:`~isgmt_train.social.train` (the two phases, the ego of
social training), :mod:`~isgmt_train.social.behaviour` (the behaviour table),
:mod:`~isgmt_train.social.run` (one ``isgmt-train social`` run and its files). The shipped
policies lie in ``data/`` (found by :func:`isgmt_train.sim.learned_social.default_social_path`).
torch is imported by those modules, not here. See ``docs/social.md``.
"""
