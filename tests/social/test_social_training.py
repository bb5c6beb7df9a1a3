"""Social training end to end: save/load round trip, a short run improves the return, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from isgmt_train.cli import run  # noqa: E402
from isgmt_train.sim.config import SimConfig  # noqa: E402
from isgmt_train.sim.learned_social import load_social_policy  # noqa: E402
from isgmt_train.sim.multiagent import MultiAgentSocialEnv  # noqa: E402
from isgmt_train.social.meta import MetaPolicy  # noqa: E402
from isgmt_train.social.ppo import PPOConfig  # noqa: E402
from isgmt_train.social.run import as_learned  # noqa: E402
from isgmt_train.social.train import SocialTrainConfig, make_ego, train_meta  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """torch on one thread (fixture in tests/conftest.py)."""


def test_save_load_round_trip_gives_identical_actions(tmp_path):
    from isgmt_train.weights import save_weights

    torch.manual_seed(0)
    meta = MetaPolicy((32, 32))
    for lin in meta.actor.layers:
        torch.nn.init.normal_(lin.weight, std=0.7)
    path = save_weights(tmp_path / "social.pt", meta.actor.state_dict(), {"network": meta.actor.spec()},
                        kind="social")
    loaded = load_social_policy(path, deterministic=True)
    config = SimConfig.from_kwargs(scenario="roundabout", beta="uniform:-1,3", beta_mode="vehicle")
    env = MultiAgentSocialEnv(config, 32, seed=4, ego_policy=2)
    obs, present = env.reset()
    n = 0
    for _ in range(30):
        x = torch.from_numpy(obs[present])
        with torch.no_grad():
            want = meta.policy(x).argmax(1).numpy()
        got = loaded.decide(env.state)
        np.testing.assert_array_equal(got[present], want)
        np.testing.assert_array_equal(as_learned(meta, deterministic=True).decide(env.state), got)
        n += len(want)
        obs, *_ = env.step(got)
        present = env.state.valid[:, 1:]
    assert n > 200


@pytest.mark.parametrize("block", [5, 10])
def test_training_rollouts_draw_the_actions_the_simulator_draws(block):
    """With coherent sampling collect_rollout draws by inverse CDF with the simulator's own numbers."""
    from isgmt_train.social.ppo import collect_rollout

    torch.manual_seed(1)
    meta = MetaPolicy((32, 32))
    for lin in meta.actor.layers:
        torch.nn.init.normal_(lin.weight, std=0.7)  # far from uniform: the draws differ by action
    meta.actor.sample_block_steps = block
    sim = as_learned(meta, deterministic=False)
    assert sim.sample_block == block
    config = SimConfig.from_kwargs(scenario="roundabout", beta="uniform:-1,3", beta_mode="vehicle")
    cfg = PPOConfig(n_envs=16, n_steps=1, sample_block=block)
    env = MultiAgentSocialEnv(config, cfg.n_envs, seed=8, ego_policy=2)
    obs, present = env.reset()
    gen = torch.Generator().manual_seed(0)
    seen = 0
    for _ in range(40):
        want = sim.decide(env.state)[present]
        roll, obs, new_present = collect_rollout(env, obs, present, meta.policy, meta.value, cfg, gen)
        np.testing.assert_array_equal(roll.actions, want)
        seen += len(want)
        present = new_present
    assert seen > 300


def test_coherent_sampling_holds_the_uniforms_for_a_block_of_steps():
    from isgmt_train.sim import core
    from isgmt_train.sim.learned_social import action_uniforms

    config = SimConfig.from_kwargs(scenario="t-intersection")
    st = core.reset(config, 3, 8)
    draws = []
    for _ in range(25):
        draws.append(action_uniforms(st, 10))
        st, *_ = core.step(st, np.full(8, 1), None)
    for t in range(25):  # no episode ends in 2.5 s
        assert np.array_equal(draws[t], draws[10 * (t // 10)])
    assert not np.array_equal(draws[9], draws[10]) and not np.array_equal(draws[19], draws[20])
    np.testing.assert_array_equal(action_uniforms(st, 1), as_learned(MetaPolicy((8,))).uniforms(st))


def _mean_return(policy, scenario, seed=99, n_worlds=64, steps=150):
    """Mean reward per present agent step of ``policy`` (sampled) from a fixed-seed start."""
    config = SimConfig.from_kwargs(scenario=scenario, beta="uniform:-1,3", beta_mode="vehicle")
    env = MultiAgentSocialEnv(config, n_worlds, seed=seed, ego_policy=make_ego("mix", config, n_worlds))
    env.reset()
    tot = cnt = 0.0
    for _ in range(steps):
        _, r, _, present, _ = env.step(policy.decide(env.state))
        tot += float(r[present].sum())
        cnt += int(present.sum())
    return tot / cnt


def test_a_short_run_improves_the_social_return():
    cfg = SocialTrainConfig(scenario="t-intersection", timesteps=2, seed=3, c=0.0,
                            ppo=PPOConfig(n_envs=64, n_steps=32, lr=1e-3))
    torch.manual_seed(cfg.seed + 1)
    before = _mean_return(as_learned(MetaPolicy(cfg.hidden), deterministic=False), cfg.scenario)
    meta, hist, cost = train_meta(cfg, None, 64 * 32 * 12)
    after = _mean_return(as_learned(meta, deterministic=False), cfg.scenario)
    assert after > before + 0.01, (before, after)
    assert cost["agent_steps"] > 0 and len(hist) == 12


@pytest.mark.parametrize("argv, match", [
    (["social", "--scenario", "highway"], "unknown scenario"),
    (["social", "--timesteps", "0"], "--timesteps"),
    (["social", "--n-envs", "0"], "--n-envs"),
    (["social", "--c", "-1"], "c (the guide KL weight)"),
    (["social", "--episodes", "0"], "--episodes"),
    (["social", "--checkpoint-every", "-1"], "--checkpoint-every"),
    (["social", "--resume", "--overwrite"], "exclude each other"),
])
def test_bad_arguments_exit_2_with_one_line(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run(argv) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("isgmt-train: error:")]
    assert len(err) == 1 and match in err[0]
    assert not (tmp_path / "runs").exists()


def test_existing_output_needs_overwrite(tmp_path, capsys):
    (tmp_path / "social.pt").write_bytes(b"x")
    assert run(["social", "--out", str(tmp_path)]) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("content, match", [
    (None, "sidecar"),  # a bare file
    ({"format": "isgmt-weights", "schema": 1, "kind": "ego", "network": {}}, "not 'social'"),
    ({"hello": 1}, "not an isgmt weights sidecar"),
])
def test_corrupt_or_foreign_social_files_on_ego_commands(tmp_path, capsys, content, match):
    f = tmp_path / "social.pt"
    f.write_bytes(b"\x80junk")
    if content is not None:
        (tmp_path / "social.json").write_text(json.dumps(content))
    assert run(["gep", "--natural", "normal:1,0.5", "--social", str(f), "--out", str(tmp_path / "o")]) == 2
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("isgmt-train: error:")]
    assert len(err) == 1 and match in err[0], err


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_shipped_defaults_load_and_carry_their_measurements(scenario):
    from isgmt_train.evaluation.policy_files import resolve_social
    from isgmt_train.sim.learned_social import LearnedSocial, default_social_path

    path = default_social_path(scenario)
    assert path is not None and path.stat().st_size + path.with_suffix(".json").stat().st_size < 2_000_000
    pol = resolve_social(str(path))
    assert isinstance(pol, LearnedSocial) and len(pol.content_sha256) == 64
    meta = pol.meta
    for key in ("scenario", "beta_bars", "d", "c", "steps", "seed", "package_version", "training_cost",
                "behaviour_table", "guide_reproduction", "interpolation"):
        assert key in meta, key
    assert meta["scenario"] == scenario and meta["d"] == 0.5 and len(meta["beta_bars"]) == 9
    assert len(meta["behaviour_table"]["rows"]) == 18
    assert all(r["episodes"] >= 500 for r in meta["behaviour_table"]["rows"])
    # what made them the default: the table's checks against the always-fast ego, and the
    # dynamics they were trained in, which travel with them
    fast = meta["behaviour_table"]["checks"]["always-fast"]
    assert fast["yield_spearman"] >= 0.9 and fast["collision_spearman"] < -0.9
    scripted = json.loads((ROOT / "benchmarks" / "social_scripted_table_diverge_leaders.json").read_text())
    for ego, check in meta["behaviour_table"]["checks"].items():
        assert check["mean_social_collision_rate"] <= scripted[scenario]["checks"][ego]["mean_social_collision_rate"]
    assert meta["sim_options"] == {"diverge_leaders": True}
    assert resolve_social("default", scenario).content_sha256 == pol.content_sha256


def test_the_social_command_trains_the_shipped_recipe_by_default(tmp_path, monkeypatch):
    import isgmt_train.social.run as social_run

    seen = []

    def capture(cfg, *a, **kw):
        seen.append(cfg)
        raise KeyboardInterrupt

    monkeypatch.setattr(social_run, "train_social", capture)
    run(["social", "--out", str(tmp_path / "a")])
    run(["social", "--out", str(tmp_path / "b"), "--init", "random", "--no-diverge-leaders"])
    shipped, plain = seen
    assert shipped == SocialTrainConfig.shipped(timesteps=shipped.timesteps, ppo=shipped.ppo)
    assert shipped.init == "imitation" and shipped.clone_kl == 1.0 and not shipped.clone_kl_meta
    assert shipped.sim_options == {"diverge_leaders": True}
    assert plain.init == "random" and plain.clone_kl == 0.0 and plain.sim_options == {}
    assert plain == SocialTrainConfig(timesteps=plain.timesteps, ppo=plain.ppo)  # the dataclass defaults


def test_rollout_holds_only_present_slots():
    from isgmt_train.social.guides import GuidePolicies
    from isgmt_train.social.ppo import collect_rollout

    config = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    env = MultiAgentSocialEnv(config, 16, seed=0, ego_policy=2)
    obs, present = env.reset()
    g = GuidePolicies((8,))
    cfg = PPOConfig(n_envs=16, n_steps=10)
    seen = []
    orig = env.step

    def spy(a):
        seen.append(env.state.valid[:, 1:].sum())
        return orig(a)

    env.step = spy
    roll, _, _ = collect_rollout(env, obs, present, g.policy, g.value, cfg, torch.Generator().manual_seed(0))
    assert len(roll.actions) == sum(seen) < roll.slot_steps
    assert (roll.obs[:, 0] == 1.0).all()  # the presence column of every sample


def test_default_names_the_shipped_policy_with_its_action_mode():
    from isgmt_train.evaluation.policy_files import resolve_social, social_record

    sampled, argmax = resolve_social("default", "roundabout"), resolve_social("Default:argmax", "roundabout")
    assert not sampled.deterministic and argmax.deterministic
    assert sampled.content_sha256 == argmax.content_sha256
    rec = social_record("default:argmax", "roundabout")
    assert rec["shipped"] is True and rec["actions"] == "argmax" and rec["content_sha256"] == sampled.content_sha256
    from isgmt_train.sim.learned_social import default_social_path

    assert "shipped" not in social_record(str(default_social_path("roundabout")), "roundabout")
    with pytest.raises(Exception, match="needs the scenario"):
        resolve_social("default")
