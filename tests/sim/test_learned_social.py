"""Learned social policies in the simulator: batched forward, determinism, files, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from isgmt_data.errors import InputError, IsgmtError, MissingInputError
from isgmt_train.sim import core, make_vector_env
from isgmt_train.sim.config import SimConfig
from isgmt_train.sim.learned_social import (
    LearnedSocial,
    load_social_policy,
    network_spec,
    softmax_sample,
)
from isgmt_train.sim.multiagent import AGENT_OBS_DIM, agent_observations

torch = pytest.importorskip("torch")


def random_policy(seed=0, hidden=(16, 16), deterministic=True, scale=1.0):
    rng = np.random.default_rng(seed)
    sizes = [AGENT_OBS_DIM, *hidden, 3]
    layers = [(rng.normal(0, scale, (b, a)), rng.normal(0, 0.1, b)) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    return LearnedSocial(layers, network_spec(hidden, 3), deterministic=deterministic), layers


def save_policy(path, layers, hidden=(16, 16), **extra):
    from isgmt_train.weights import save_weights

    sd = {}
    for k, (w, b) in enumerate(layers):
        sd[f"layers.{k}.weight"] = torch.tensor(w, dtype=torch.float32)
        sd[f"layers.{k}.bias"] = torch.tensor(b, dtype=torch.float32)
    return save_weights(path, sd, {"network": network_spec(hidden, 3), **extra}, kind="social")


def rollout(social, n_worlds=16, steps=40, seed=3, offset=0, **cfg):
    config = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle", **cfg)
    st = core.reset(config, seed, n_worlds, world_offset=offset)
    trace = []
    for _ in range(steps):
        st, r, te, tr, info = core.step(st, np.full(n_worlds, 2), social)
        trace.append((st.v.copy(), info["social_reward"].copy()))
        st = core.reset_worlds(st, te | tr)
    return trace


def test_forward_matches_a_plain_mlp_and_only_present_slots_act():
    pol, layers = random_policy()
    config = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(config, 1, 32)
    obs = agent_observations(st)
    h = obs.astype(np.float64)
    for k, (w, b) in enumerate(layers):
        h = h @ w.T + b
        if k < len(layers) - 1:
            h = np.tanh(h)
    present = st.valid[:, 1:]
    acts = pol.decide(st)
    np.testing.assert_allclose(pol.logits(obs[present]), h[present], rtol=1e-4, atol=1e-4)
    np.testing.assert_array_equal(acts[present], h[present].argmax(1))
    assert (acts[~present] == 0).all() and present.any() and (~present).any()
    # an absent slot's observation is never evaluated: garbage in it changes nothing
    calls = []
    orig = pol.logits
    pol.logits = lambda x: (calls.append(len(x)), orig(x))[1]
    pol.decide(st)
    assert calls == [int(present.sum())]


def test_softmax_sample_matches_the_probabilities():
    logits = np.log(np.array([[0.2, 0.5, 0.3]] * 200_000))
    u = np.random.default_rng(0).random(len(logits))
    a = softmax_sample(logits, u)
    freq = np.bincount(a, minlength=3) / len(a)
    np.testing.assert_allclose(freq, [0.2, 0.5, 0.3], atol=4 * np.sqrt(0.25 / len(a)))


@pytest.mark.parametrize("deterministic", [True, False])
def test_seeded_rollouts_repeat_and_do_not_depend_on_batching(deterministic):
    pol, _ = random_policy(deterministic=deterministic, scale=0.3)
    a = rollout(pol, n_worlds=16)
    b = rollout(pol, n_worlds=16)
    for (va, ra), (vb, rb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(va, vb)
        np.testing.assert_array_equal(ra, rb)
    # the same 16 worlds as two envs of 8 (world_offset): identical
    lo, hi = rollout(pol, n_worlds=8), rollout(pol, n_worlds=8, offset=8)
    for (va, _), (vl, _), (vh, _) in zip(a, lo, hi, strict=True):
        np.testing.assert_array_equal(va, np.concatenate([vl, vh]))


def test_sampled_actions_differ_from_argmax_and_between_seeds():
    det, _ = random_policy(deterministic=True, scale=0.3)
    smp, _ = random_policy(deterministic=False, scale=0.3)
    config = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(config, 5, 64)
    present = st.valid[:, 1:]
    assert (det.decide(st)[present] != smp.decide(st)[present]).any()
    st2 = core.reset(config, 6, 64)
    assert not np.array_equal(smp.uniforms(st), smp.uniforms(st2))
    # the draws are fresh at every step of every episode
    st3, *_ = core.step(st, np.full(64, 1), smp)
    assert not np.array_equal(smp.uniforms(st), smp.uniforms(st3))


def test_policy_decides_once_per_policy_step():
    pol, _ = random_policy()
    calls = []
    orig = pol.decide
    pol.decide = lambda s: (calls.append(1), orig(s))[1]
    config = SimConfig.from_kwargs(scenario="roundabout", action_repeat=4)
    st = core.reset(config, 0, 4)
    core.step(st, np.zeros(4, np.int64), pol)
    assert len(calls) == 1


def test_vector_env_takes_a_policy_file(tmp_path):
    pol, layers = random_policy(deterministic=False, scale=0.3)
    path = save_policy(tmp_path / "social.pt", layers)
    loaded = load_social_policy(tmp_path)  # a folder holding social.pt
    assert loaded.content_sha256 == json.loads((tmp_path / "social.json").read_text())["content_sha256"]
    assert not loaded.deterministic  # sampled by default

    def run(social):
        env = make_vector_env("t-intersection", 8, seed=2, beta="uniform:-1,3", social=social)
        env.reset()
        return np.stack([env.step(np.full(8, 2))[0] for _ in range(30)])

    runs = [run(s) for s in (str(path), path, loaded, pol, f"{path}:sampled")]
    for r in runs[1:]:
        np.testing.assert_allclose(r, runs[0], atol=1e-6)
    argmax = [run(s) for s in (f"{path}:argmax", f"{tmp_path}:argmax", random_policy(deterministic=True, scale=0.3)[0])]
    assert load_social_policy(f"{path}:argmax").deterministic
    assert not load_social_policy(f"{path}:argmax", deterministic=False).deterministic
    for r in argmax[1:]:
        np.testing.assert_allclose(r, argmax[0], atol=1e-6)
    assert not np.allclose(argmax[0], runs[0])
    # and it is not the scripted model
    env = make_vector_env("t-intersection", 8, seed=2, beta="uniform:-1,3")
    env.reset()
    assert not np.allclose(np.stack([env.step(np.full(8, 2))[0] for _ in range(30)]), runs[0])


def test_bad_policy_files_give_one_line_errors(tmp_path):
    _, layers = random_policy()
    path = save_policy(tmp_path / "a" / "social.pt", layers)
    with pytest.raises(MissingInputError, match="no such file"):
        load_social_policy(tmp_path / "nope.pt")
    # corrupt bytes
    bad = tmp_path / "a" / "social.pt"
    bad.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(InputError, match="do not match"):
        load_social_policy(bad)
    # an ego policy file (another kind)
    from isgmt_train.weights import save_weights

    ego = save_weights(tmp_path / "ego.pt", {"layers.0.weight": torch.zeros(3, 14)},
                       {"network": {"type": "ego"}}, kind="ego")
    with pytest.raises(InputError, match="not 'social'"):
        load_social_policy(ego)
    # a sidecar whose shapes disagree with the weights / another observation layout
    p2 = save_policy(tmp_path / "b.pt", layers, hidden=(16, 16))
    side = json.loads((tmp_path / "b.json").read_text())
    from isgmt_train.weights import load_weights

    sd, _ = load_weights(p2, kind="social")
    wrong = save_weights(tmp_path / "c.pt", sd, {"network": network_spec((16, 8), 3)}, kind="social")
    with pytest.raises(InputError, match="shape"):
        load_social_policy(wrong)
    spec = dict(side["network"], observation_version=99)
    old = save_weights(tmp_path / "d.pt", sd, {"network": spec}, kind="social")
    with pytest.raises(InputError, match="retrain"):
        load_social_policy(old)
    # a foreign JSON beside it
    (tmp_path / "e.pt").write_bytes(b"junk")
    (tmp_path / "e.json").write_text("{}")
    with pytest.raises(InputError, match="not an isgmt weights sidecar"):
        load_social_policy(tmp_path / "e.pt")
    for target in (tmp_path / "e.pt", tmp_path / "nope.pt", wrong, old, bad):
        with pytest.raises(IsgmtError) as info:
            load_social_policy(target)
        assert "\n" not in str(info.value)


def test_wrong_speed_count_is_refused():
    pol, _ = random_policy()
    config = SimConfig.from_kwargs(scenario="t-intersection", social_speeds=(0.0, 3.0, 6.0, 9.0))
    st = core.reset(config, 0, 2)
    with pytest.raises(InputError, match="social_speeds"):
        core.step(st, np.zeros(2, np.int64), pol)


def test_vector_env_refuses_a_bad_social_argument():
    with pytest.raises(InputError, match="social must be"):
        make_vector_env("t-intersection", 2, social=3)


@pytest.mark.parametrize("scenario", ["t-intersection", "roundabout"])
def test_present_observations_equal_the_numpy_agent_observations(scenario):
    from isgmt_train.sim.learned_social import present_observations

    config = SimConfig.from_kwargs(scenario=scenario, beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(config, 8, 64)
    checked = 0
    for _ in range(60):
        want = agent_observations(st)[st.valid[:, 1:]]
        got = present_observations(st)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
        checked += len(got)
        st, _, te, tr, _ = core.step(st, np.full(64, 2), None)
        st = core.reset_worlds(st, te | tr)
    assert checked > 1000


def _reference_conflicts(st, w, i):
    """The conflict blocks of slot i of world w, by the definition in multiagent's docstring (plain Python)."""
    lay, cfg = st.layout, st.config
    half, R, vref = 0.5 * cfg.vehicle_length, cfg.obs_range, lay.v_ref
    ri, si = st.route[w, i], st.s[w, i]
    found = []
    for j in range(1, st.n_vehicles):
        if j == i or not st.valid[w, j]:
            continue
        rj, sj, vj = st.route[w, j], st.s[w, j], st.v[w, j]
        best = None
        for k in range(lay.conf_ok.shape[2]):
            if not lay.conf_ok[ri, rj, k]:
                continue
            alo, ahi = np.float32(lay.conf_alo[ri, rj, k]), np.float32(lay.conf_ahi[ri, rj, k])
            blo, bhi = np.float32(lay.conf_blo[ri, rj, k]), np.float32(lay.conf_bhi[ri, rj, k])
            d_i, d_j = alo - half - si, blo - half - sj
            if not (ahi + half - si > 0 and bhi + half - sj > 0 and d_i < R and d_j < R):
                continue
            urgency = max(d_j, 0.0) / max(vj, 1.0)
            if best is None or urgency < best[0]:
                best = (urgency, d_i, d_j, vj, float(lay.conf_a_yields[ri, rj, k]))
        if best is not None:
            found.append((best, j))
    found.sort(key=lambda f: (f[0][0], f[1]))  # most urgent first, ties in slot order
    out = np.zeros(10)
    for n, ((_, d_i, d_j, vj, y), _) in enumerate(found[:2]):
        out[5 * n:5 * n + 5] = [1.0, np.clip(d_i / R, -1, 1), np.clip(d_j / R, -1, 1), vj / vref, y]
    return out


def test_conflict_blocks_hold_the_most_urgent_conflicting_social_vehicles():
    from isgmt_train.sim.multiagent import BASE_OBS_DIM

    config = SimConfig.from_kwargs(scenario="roundabout", beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(config, 7, 32)
    n_checked = n_two = 0
    for t in range(120):
        st, _, te, tr, _ = core.step(st, np.full(32, 1), None)
        st = core.reset_worlds(st, te | tr)
        if t % 20:
            continue
        obs = agent_observations(st)
        for w in range(st.n_worlds):
            for i in range(1, st.n_vehicles):
                if st.valid[w, i]:
                    ref = _reference_conflicts(st, w, i)
                    np.testing.assert_allclose(obs[w, i - 1, BASE_OBS_DIM:], ref, rtol=1e-5, atol=1e-5)
                    n_checked += ref[0] > 0
                    n_two += ref[5] > 0
    assert n_checked > 100 and n_two > 20  # the roundabout has circulating traffic to see


def test_t_intersection_social_routes_never_conflict():
    """Its two social routes (E-W, W-E) share no zone: their conflict blocks stay empty."""
    from isgmt_train.sim.multiagent import BASE_OBS_DIM

    config = SimConfig.from_kwargs(scenario="t-intersection", beta="uniform:-1,3", beta_mode="vehicle")
    st = core.reset(config, 7, 32)
    for _ in range(60):
        st, _, te, tr, _ = core.step(st, np.full(32, 1), None)
        st = core.reset_worlds(st, te | tr)
    assert not agent_observations(st)[..., BASE_OBS_DIM:].any()


def test_compiled_tanh_is_within_float32_rounding_of_tanh():
    from isgmt_train.sim.learned_social import _dense_columns

    x = np.linspace(-12, 12, 200_001, dtype=np.float32)[None, :]  # one input, agents in columns
    out = np.empty_like(x)
    _dense_columns(x, np.ones((1, 1), np.float32), np.zeros(1, np.float32), 1, out, x.shape[1],
                   np.zeros(1, np.int64), 1)
    exact = np.tanh(x[0].astype(np.float64))
    assert np.abs(out[0] - exact).max() < 1e-6
    assert (np.abs(out) <= 1).all()  # bounded (not monotone to the ulp: a rational approximation)
