"""Warm start by imitation (``init="imitation"``): the expert, behaviour cloning, the recorded option."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from isgmt_data.errors import InputError  # noqa: E402
from isgmt_train.cli import run  # noqa: E402
from isgmt_train.sim import core  # noqa: E402
from isgmt_train.sim.config import SimConfig  # noqa: E402
from isgmt_train.sim.multiagent import MultiAgentSocialEnv  # noqa: E402
from isgmt_train.sim.social import ScriptedSocial  # noqa: E402
from isgmt_train.social.guides import BETA_BARS, DiscreteBetas, GuidePolicies  # noqa: E402
from isgmt_train.social.imitation import (  # noqa: E402
    EGO_RULE_DEFAULTS,
    EgoGapRule,
    GapRule,
    ScriptedExpert,
    behaviour_cloning,
    collect_demonstrations,
    make_expert,
)
from isgmt_train.social.ppo import PPOConfig  # noqa: E402
from isgmt_train.social.run import train_social  # noqa: E402
from isgmt_train.social.train import SocialTrainConfig, train_guides, train_meta  # noqa: E402


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """torch on one thread (fixture in tests/conftest.py)."""


def _env(n=16, seed=3):
    config = SimConfig.from_kwargs(scenario="roundabout", beta=DiscreteBetas(BETA_BARS), beta_mode="vehicle")
    return MultiAgentSocialEnv(config, n, seed=seed, ego_policy=2)


def test_scripted_expert_stops_exactly_where_the_model_waits_close_to_an_entry():
    env = _env()
    env.reset()
    expert = ScriptedExpert(horizon=15.0)
    speeds = np.asarray(env.config.social_speeds)
    stops = 0
    for _ in range(150):
        st = env.state
        a = expert.decide(st)
        gap = ScriptedSocial.stop_gaps(st)[:, 1:]
        pres = st.valid[:, 1:]
        wait = pres & (gap < 15.0)
        assert np.all(a[wait] == 0)
        go = pres & ~wait
        want = np.abs(st.v_des[:, 1:][go][:, None] - speeds).argmin(-1)
        np.testing.assert_array_equal(a[go], want)
        stops += int(wait.sum())
        env.step(a)
    assert stops > 50  # the roundabout makes the model wait


def test_behaviour_cloning_lowers_the_imitation_loss_and_fits_the_expert():
    env = _env(n=32)
    demos = collect_demonstrations(env, ScriptedExpert(), 200, 0.99)
    assert len(demos.actions) > 5000 and (demos.actions == 0).mean() > 0.02
    torch.manual_seed(0)
    model = GuidePolicies((32, 32))
    hist = behaviour_cloning(model, demos, epochs=8, minibatch=1024, lr=3e-3, gen=torch.Generator().manual_seed(0))
    assert hist[0]["imitation_loss"] == pytest.approx(np.log(3), abs=0.05)  # near-uniform start
    assert hist[-1]["imitation_loss"] < 0.5 * hist[0]["imitation_loss"]
    assert hist[-1]["value_loss"] < hist[0]["value_loss"]
    # the clone brakes where the expert brakes, on states it was not trained on
    test = collect_demonstrations(_env(n=32, seed=11), ScriptedExpert(), 200, 0.99)
    with torch.no_grad():
        pick = model.policy(torch.from_numpy(test.obs)).argmax(-1).numpy()
    stop = test.actions == 0
    assert (pick[stop] == 0).mean() > 0.6 and (pick[~stop] == 0).mean() < 0.05


def test_dagger_rounds_label_the_drivers_states_with_the_expert():
    """With a driver the expert still labels, but the states (and returns) are the driver's."""
    expert = ScriptedExpert()
    own = collect_demonstrations(_env(seed=5), expert, 120, 0.99)
    fast = collect_demonstrations(_env(seed=5), expert, 120, 0.99, driver=lambda obs: np.full(len(obs), 2))
    assert (fast.actions == 0).any() and (own.actions == 0).any()
    assert not np.array_equal(own.obs[:2000], fast.obs[:2000])
    # the labels are the expert's decisions at the driver's states, not the driver's actions
    env = _env(seed=5)
    obs, present = env.reset()
    want = []
    for _ in range(120):
        want.append(expert.decide(env.state)[present])
        obs, *_ = env.step(np.full(present.shape, 2))
        present = env.state.valid[:, 1:].copy()
    np.testing.assert_array_equal(fast.actions, np.concatenate(want))


def test_gap_rule_is_an_expert_too():
    env = _env()
    demos = collect_demonstrations(env, GapRule(), 100, 0.99)
    assert set(np.unique(demos.actions)) <= {0, 2} and (demos.actions == 0).any()


def _cfg(**kw):
    kw = {"timesteps": 2 * 256, "ppo": PPOConfig(n_envs=4, minibatch=512), **kw}
    return SocialTrainConfig(scenario="roundabout", seed=4, init="imitation", imitation_steps=40, imitation_epochs=2,
                             imitation_minibatch=512, imitation_rounds=1, **kw)


def test_imitation_start_differs_from_random_and_seeded_runs_reproduce():
    a, _, cost_a = train_guides(_cfg(), 256)
    b, _, cost_b = train_guides(_cfg(), 256)
    r, _, cost_r = train_guides(SocialTrainConfig(scenario="roundabout", timesteps=512, seed=4,
                                                  ppo=PPOConfig(n_envs=4, minibatch=512)), 256)
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        np.testing.assert_array_equal(va.numpy(), vb.numpy(), err_msg=k)
    assert any(not torch.equal(va, vr) for va, vr in zip(a.state_dict().values(), r.state_dict().values(),
                                                         strict=True))
    assert cost_a["imitation"]["history"] == cost_b["imitation"]["history"]
    assert len(cost_a["imitation"]["history"]) == 6 and cost_a["imitation"]["world_steps"] == 2 * 40 * 4
    assert "imitation" not in cost_r


def test_the_option_is_recorded_in_the_sidecars(tmp_path):
    path = train_social(_cfg(), tmp_path, n_episodes=2)
    side = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    assert side["init"] == "imitation"
    assert side["imitation"] == {"expert": "gap-rule", "steps": 40, "epochs": 2, "minibatch": 512,
                                 "rounds": 1, "horizon_m": 15.0}
    for phase in ("guides", "meta"):
        bc = side["training_cost"][phase]["imitation"]["history"]
        assert [(h["round"], h["epoch"]) for h in bc] == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2)]
    g = json.loads((tmp_path / "guides.json").read_text(encoding="utf-8"))
    assert g["init"] == "imitation"


def test_the_ego_rule_expert_and_its_margin_law_are_recorded(tmp_path):
    path = train_social(_cfg(imitation_expert="gap-rule-ego"), tmp_path, n_episodes=2)
    side = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    assert side["imitation"]["expert"] == "gap-rule-ego"
    assert side["imitation"]["ego_margin"] == EGO_RULE_DEFAULTS
    rule = make_expert("gap-rule-ego", 12.0)
    assert isinstance(rule, EgoGapRule) and rule.horizon == 12.0 and rule.margin0 == EGO_RULE_DEFAULTS["margin0"]


def test_bad_init_values():
    with pytest.raises(InputError, match="--init"):
        SocialTrainConfig(init="pretrained")
    with pytest.raises(InputError, match="imitation expert"):
        SocialTrainConfig(init="imitation", imitation_expert="human")


@pytest.mark.parametrize("argv, match", [(["--init", "warm"], "--init"),
                                         (["--init", "imitation", "--imitation-expert", "human"], "imitation expert"),
                                         (["--init", "random", "--clone-kl", "1"], "--clone-kl needs --init imitation"),
                                         (["--init", "imitation", "--clone-kl", "-1"], "--clone-kl must be >= 0")])
def test_cli_bad_init_exits_2_with_one_line(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run(["social", *argv]) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("isgmt-train: error:")]
    assert len(err) == 1 and match in err[0]


class _Stop(Exception):
    pass


def test_a_stopped_imitation_run_resumes_to_the_same_files(tmp_path):
    from isgmt_train.weights import load_weights

    full, part = tmp_path / "full", tmp_path / "part"
    train_social(_cfg(), full, n_episodes=2, checkpoint_every=1)
    calls = []

    def stop_after_first(done, total):
        calls.append(done)
        if len(calls) == 1:  # one PPO rollout after the guides' imitation
            raise _Stop

    with pytest.raises(_Stop):
        train_social(_cfg(), part, stop_after_first, n_episodes=2, checkpoint_every=1)
    train_social(_cfg(), part, n_episodes=2, checkpoint_every=1, resume=True)
    for name, kind in (("social.pt", "social"), ("guides.pt", "social-guides")):
        (sa, ma), (sb, mb) = load_weights(full / name, kind=kind), load_weights(part / name, kind=kind)
        for k in sa:
            np.testing.assert_array_equal(sa[k].numpy(), sb[k].numpy(), err_msg=f"{name}: {k}")
        assert ma["init"] == mb["init"] == "imitation"
    ca = json.loads((full / "social.json").read_text(encoding="utf-8"))["training_cost"]
    cb = json.loads((part / "social.json").read_text(encoding="utf-8"))["training_cost"]
    for phase in ("guides", "meta"):
        assert ca[phase]["imitation"]["history"] == cb[phase]["imitation"]["history"]


def test_clone_kl_settings():
    with pytest.raises(InputError, match="--clone-kl needs --init imitation"):
        SocialTrainConfig(clone_kl=1.0)
    with pytest.raises(InputError, match="--clone-kl must be >= 0"):
        SocialTrainConfig(init="imitation", clone_kl=-0.1)
    fixed = SocialTrainConfig(init="imitation", clone_kl=2.0)
    annealed = SocialTrainConfig(init="imitation", clone_kl=2.0, clone_kl_anneal=True)
    assert [fixed.clone_kl_weight(d, 100) for d in (0, 50, 100)] == [2.0, 2.0, 2.0]
    assert [annealed.clone_kl_weight(d, 100) for d in (0, 50, 100, 150)] == [2.0, 1.0, 0.0, 0.0]


def _kl_to(clone, model, obs):
    with torch.no_grad():
        lp = torch.log_softmax(clone.policy(obs), -1)
        lq = torch.log_softmax(model.policy(obs), -1)
    return float((lp.exp() * (lp - lq)).sum(-1).mean())


def test_clone_kl_keeps_the_guides_near_the_frozen_clone(monkeypatch):
    """Same seeds, same imitation: PPO with a heavy clone KL ends nearer the clone than PPO without it."""
    import isgmt_train.social.train as train_mod

    clones = []
    real = train_mod._frozen_clone

    def keep(cfg, phase, model, saved):
        clone = real(cfg, phase, model, saved)
        clones.append(clone)
        return clone

    monkeypatch.setattr(train_mod, "_frozen_clone", keep)
    kw = {"timesteps": 2 * 1024, "ppo": PPOConfig(n_envs=4, minibatch=256, epochs=4, lr=3e-3)}
    free, hist_free, _ = train_guides(_cfg(**kw), 1024)
    held, hist_held, _ = train_guides(_cfg(clone_kl=10.0, **kw), 1024)
    clone = clones[-1]
    assert clones[0] is None and clone is not None
    assert all(not p.requires_grad for p in clone.parameters())
    obs = torch.from_numpy(collect_demonstrations(_env(n=16, seed=21), GapRule(), 100, 0.99).obs)
    kl_free, kl_held = _kl_to(clone, free, obs), _kl_to(clone, held, obs)
    assert kl_held < 0.5 * kl_free, (kl_held, kl_free)
    assert all(h["clone_kl_weight"] == 10.0 and h["clone_kl"] >= 0 for h in hist_held)
    assert "clone_kl" not in hist_free[0]


def test_a_stopped_clone_kl_run_resumes_to_the_same_files(tmp_path):
    """The frozen clone is in the checkpoints: a resumed run with an annealed clone KL writes the same files."""
    from isgmt_train.weights import load_weights

    cfg = _cfg(timesteps=4 * 256, clone_kl=1.0, clone_kl_anneal=True)
    full, part = tmp_path / "full", tmp_path / "part"
    train_social(cfg, full, n_episodes=2, checkpoint_every=1)
    calls = []

    def stop_after_first(done, total):
        calls.append(done)
        if len(calls) == 1:
            raise _Stop

    with pytest.raises(_Stop):
        train_social(cfg, part, stop_after_first, n_episodes=2, checkpoint_every=1)
    train_social(cfg, part, n_episodes=2, checkpoint_every=1, resume=True)
    for name, kind in (("social.pt", "social"), ("guides.pt", "social-guides")):
        (sa, ma), (sb, mb) = load_weights(full / name, kind=kind), load_weights(part / name, kind=kind)
        for k in sa:
            np.testing.assert_array_equal(sa[k].numpy(), sb[k].numpy(), err_msg=f"{name}: {k}")
        assert ma["clone_kl"] == mb["clone_kl"] == {"weight": 1.0, "anneal": True, "meta": False}
    ha = json.loads((full / "social.json").read_text(encoding="utf-8"))["history"]
    hb = json.loads((part / "social.json").read_text(encoding="utf-8"))["history"]
    assert json.dumps(ha) == json.dumps(hb)
    assert [h["clone_kl_weight"] for h in ha["guides"]] == [1.0, 0.5]


def _ego_meeting(betas, lead_s, name="N-E", gives_way=True):
    """Roundabout worlds with one social vehicle on route ``name``, 10 m before the zone it shares with the ego (E-W)
    at 9 m/s, and the ego at 9 m/s reaching that zone ``lead_s`` s after it; β of the vehicle per world."""
    cfg = SimConfig.from_kwargs(scenario="roundabout")
    st = core.reset(cfg, 0, len(betas))
    lay, half = st.layout, 0.5 * cfg.vehicle_length
    r = lay.names.index(name)
    assert lay.conf_ok[r, lay.ego_route, 0] and lay.conf_a_yields[r, lay.ego_route, 0] == gives_way
    valid = np.zeros_like(st.valid)
    valid[:, :2] = True
    route, s, v, beta = st.route.copy(), st.s.copy(), st.v.copy(), st.beta.copy()
    route[:, 1] = r
    s[:, 1] = lay.conf_alo[r, lay.ego_route, 0] - half - 10.0
    s[:, 0] = lay.conf_blo[r, lay.ego_route, 0] - half - 9.0 * (10.0 / 9.0 + lead_s)
    v[:, :2] = 9.0
    beta[:, 1] = betas
    return st.replace(valid=valid, route=route, s=s, v=v, beta=beta)


def test_ego_gap_rule_yields_to_the_ego_at_a_high_beta_margin_only():
    """The ego reaches the shared zone 1 s after the vehicle: margin −1 s at β = −1 (go), 3 s at β = 3 (stop)."""
    st = _ego_meeting([-1.0, 0.0, 1.0, 3.0], lead_s=1.0)
    rule = EgoGapRule(margin0=-1.0, margin_slope=1.0)
    has, d_own, d_ego, gives_way = rule.ego_block(st)
    assert has[:, 0].all() and gives_way[:, 0].all() and not has[:, 1:].any()
    np.testing.assert_allclose(d_own[:, 0], 10.0, atol=1e-9)
    np.testing.assert_allclose(d_ego[:, 0], 19.0, atol=1e-9)
    # margins −1, 0, 1, 3 s against the ego's 1 s lag: go, go, go (1 is not < 1), stop
    np.testing.assert_array_equal(rule.decide(st)[:, 0], [2, 2, 2, 0])
    np.testing.assert_array_equal(GapRule().decide(st)[:, 0], [2, 2, 2, 2])  # GapRule ignores the ego
    # priority_relief lowers the margin only where the vehicle has the right of way (S-N on the ring vs the
    # entering ego): β = 3's 3 s becomes 0.5 s < 1 s, so it goes; on N-E (it gives way) it still stops
    relieved = EgoGapRule(margin0=-1.0, margin_slope=1.0, priority_relief=2.5)
    np.testing.assert_array_equal(relieved.decide(st)[:, 0], [2, 2, 2, 0])
    ring = _ego_meeting([-1.0, 3.0], lead_s=1.0, name="S-N", gives_way=False)
    np.testing.assert_array_equal(rule.decide(ring)[:, 0], [2, 0])
    np.testing.assert_array_equal(relieved.decide(ring)[:, 0], [2, 2])
    # an ego far beyond the observation range is not a conflict
    far = _ego_meeting([3.0], lead_s=10.0)
    assert not rule.ego_block(far)[0].any() and rule.decide(far)[0, 0] == 2


def test_ego_gap_rule_adds_only_stops_to_gap_rule_and_gap_rule_is_unchanged():
    """On roundabout rollouts EgoGapRule's actions are GapRule's except extra stops where the ego block is live."""
    env = _env(n=16, seed=7)
    env.reset()
    base, rule = GapRule(), EgoGapRule(margin0=-1.0, margin_slope=1.0, priority_relief=1.5)
    assert (base.horizon, base.yield_to_earlier) == (15.0, True)
    extra = 0
    for _ in range(150):
        a0, a = base.decide(env.state), rule.decide(env.state)
        diff = a != a0
        has, d_own, *_ = rule.ego_block(env.state)
        assert np.all(a[diff] == 0) and np.all(has[diff]) and np.all((d_own[diff] > 0) & (d_own[diff] < 15.0))
        extra += int(diff.sum())
        env.step(a)
    assert extra > 20


def test_sim_options_reach_every_world_of_the_run_and_the_sidecar(tmp_path, monkeypatch):
    import isgmt_train.sim.multiagent as multiagent

    seen = []
    init = multiagent.MultiAgentSocialEnv.__init__

    def spy(self, config, *a, **kw):
        seen.append(config.diverge_leaders)
        init(self, config, *a, **kw)

    monkeypatch.setattr(multiagent.MultiAgentSocialEnv, "__init__", spy)
    path = train_social(_cfg(sim_options={"diverge_leaders": True}), tmp_path, n_episodes=2)
    side = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
    # guides, meta, their demonstrations (2 rounds each) and the guide reproduction: all with the option
    assert len(seen) >= 7 and all(seen), seen
    assert side["sim_options"] == {"diverge_leaders": True}
    assert side["behaviour_table"]["sim_options"] == {"diverge_leaders": True}
    seen.clear()
    train_social(_cfg(), tmp_path / "plain", n_episodes=2)
    assert seen and not any(seen)


@pytest.mark.parametrize("opts, match", [({"warp": 1}, "unknown option"), ({"beta": 1.0}, "cannot set beta")])
def test_bad_sim_options_are_refused(opts, match):
    with pytest.raises(InputError, match=match):
        SocialTrainConfig(sim_options=opts)


def test_without_clone_kl_meta_the_meta_phase_is_eq3_alone(monkeypatch):
    """``clone_kl_meta=False``: the guides keep the clone KL, the meta phase has no clone (and no clone KL rows)."""
    import isgmt_train.social.train as train_mod

    phases = []
    real = train_mod._frozen_clone

    def keep(cfg, phase, model, saved):
        clone = real(cfg, phase, model, saved)
        phases.append((phase, clone is not None))
        return clone

    monkeypatch.setattr(train_mod, "_frozen_clone", keep)
    cfg = _cfg(clone_kl=1.0, clone_kl_meta=False)
    guides, hist_g, _ = train_guides(cfg, 256)
    _meta, hist_m, _ = train_meta(cfg, guides, 256)
    assert phases == [("guides", True), ("meta", False)]
    assert "clone_kl" in hist_g[0] and "clone_kl" not in hist_m[0] and "guide_kl" in hist_m[0]
    assert cfg.uses_clone_kl("guides") and not cfg.uses_clone_kl("meta")
    assert _cfg(clone_kl=1.0, clone_kl_meta=True).uses_clone_kl("meta") and not _cfg().uses_clone_kl("guides")


def _kl_to_guides(meta, guides, obs, d):
    """Mean eq. 3 guide KL of ``meta`` over the states ``obs`` (β in column 1)."""
    from isgmt_train.social.meta import guide_kl, guide_targets

    probs, mask = guide_targets(guides, obs, d)
    with torch.no_grad():
        return float(guide_kl(meta.policy(torch.from_numpy(obs)), probs, mask).mean())


def test_distilling_the_guides_brings_the_meta_policy_to_them():
    """``distil_guides``: the meta phase starts nearer the guides (eq. 3's KL), and the start is recorded."""
    cfg = _cfg(distil_guides=True, distil_epochs=6)
    guides, _, _ = train_guides(cfg, 256)
    torch.manual_seed(1)
    env = _env(n=8, seed=31)
    obs = collect_demonstrations(env, GapRule(), 60, 0.99).obs
    obs[:, 1] = np.random.default_rng(0).uniform(-1, 3, len(obs)).astype(np.float32)  # the meta phase's β

    plain, _, cost_plain = train_meta(_cfg(), guides, 1)
    dist, _, cost = train_meta(cfg, guides, 1)
    hist = cost["imitation"]["distillation"]["history"]
    assert [h["epoch"] for h in hist] == list(range(7)) and hist[-1]["guide_kl"] < 0.5 * hist[0]["guide_kl"]
    # on states it was not fitted on (a small set here)
    assert _kl_to_guides(dist, guides, obs, cfg.d) < 0.9 * _kl_to_guides(plain, guides, obs, cfg.d)
    assert "distillation" not in cost_plain["imitation"]
    with pytest.raises(InputError, match="distil_epochs"):
        _cfg(distil_guides=True, distil_epochs=0)


def test_the_polish_brings_the_trained_meta_policy_to_the_guides():
    """``polish_epochs``: after the meta phase's PPO, eq. 3's KL term alone; recorded in the cost."""
    def plain_cfg(**kw):  # random start: no imitation to pay for
        return SocialTrainConfig(scenario="roundabout", seed=4, timesteps=512, ppo=PPOConfig(n_envs=4, minibatch=512),
                                 **kw)

    cfg = plain_cfg(polish_epochs=6, polish_steps=30, polish_minibatch=256)
    guides, _, _ = train_guides(cfg, 256)
    env = _env(n=8, seed=37)
    obs = collect_demonstrations(env, GapRule(), 60, 0.99).obs
    obs[:, 1] = np.random.default_rng(1).uniform(-1, 3, len(obs)).astype(np.float32)

    plain, _, cost_plain = train_meta(plain_cfg(), guides, 1)
    polished, _, cost = train_meta(cfg, guides, 1)
    hist = cost["polish"]["history"]
    assert [h["epoch"] for h in hist] == list(range(7))
    assert all(b["guide_kl"] < a["guide_kl"] for a, b in zip(hist, hist[1:], strict=False))
    # the same PPO phase (same seeds) before it: the polish is what moves the policy
    assert hist[0]["guide_kl"] == pytest.approx(_kl_to_guides(plain, guides, obs, cfg.d), rel=0.5)
    # on states it was not fitted on
    assert _kl_to_guides(polished, guides, obs, cfg.d) < 0.8 * _kl_to_guides(plain, guides, obs, cfg.d)
    assert "polish" not in cost_plain and cost["polish"]["samples"] > 0
    again, _, _ = train_meta(cfg, guides, 1)  # its own seeded generator: reproducible
    for a, b in zip(polished.actor.parameters(), again.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    for bad in ({"polish_epochs": -1}, {"polish_steps": 0}, {"polish_lr": 0.0}):
        with pytest.raises(InputError, match="polish"):
            plain_cfg(**bad)


def test_the_meta_policy_can_be_wider_than_the_guides():
    """``meta_hidden``: the meta-policy's own widths; the guides keep ``hidden``."""
    cfg = SocialTrainConfig(scenario="roundabout", seed=4, timesteps=512, ppo=PPOConfig(n_envs=4, minibatch=512),
                            hidden=(16, 16), meta_hidden=(24, 24))  # random start: no imitation to pay for
    guides, _, _ = train_guides(cfg, 1)
    meta, _, _ = train_meta(cfg, guides, 1)
    assert guides.actor.hidden == [16, 16] and meta.actor.hidden == [24, 24] and meta.critic.hidden == [24, 24]
    assert _cfg(hidden=(16,)).meta_widths() == (16,)
    with pytest.raises(InputError, match="meta_hidden"):
        _cfg(meta_hidden=(0, 8))
