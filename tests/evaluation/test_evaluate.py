"""evaluate_policy on policy callables: report, agreement with direct rollouts, seeds, refusals."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from isgmt_data.errors import InputError, MissingInputError
from isgmt_train.evaluation import (
    METRIC_COLUMNS,
    evaluate_policy,
    run_episodes,
    subseed,
    write_report,
)
from isgmt_train.evaluation.policy_files import resolve_social
from isgmt_train.sim.outcomes import COLLISION, OUTCOME_CODES, OUTCOMES, TIMEOUT

NAT = "normal:1.5,0.5"
SIM = {"time_limit": 6.0}  # [s]: short episodes keep the test fast
BUDGET = dict(episodes=60, ce_episodes=40, max_iter=2)
#: Fields that differ between two runs of the same evaluation (clock, machine speed).
TIMING = ("created", "wall_time_s", "episodes_per_s")


def go(obs):
    """Always the fastest target speed, whatever the traffic."""
    return np.full(len(obs), 2)


def brake(obs):
    """Always target speed 0: the ego stands at its start."""
    return np.zeros(len(obs), int)


def _evaluate(policy=go, seed=0, **kw):
    return evaluate_policy(policy, NAT, seed=seed, scenario="t-intersection", sim_options=SIM,
                           **{**BUDGET, **kw})


def _untimed(report):
    return {k: v for k, v in report.items() if k not in TIMING}


@pytest.fixture(scope="module")
def go_run():
    return _evaluate(go, seed=0)


def test_report_fields_and_counts(go_run):
    report, ce = go_run
    assert {"kind", "package_version", "ego", "policy", "scenario", "natural", "p_nat", "seed",
            "settings", "rates", "estimate", "ce", *TIMING} <= set(report)
    assert report["scenario"] == "t-intersection" and report["ego"] == "<go>"
    assert report["policy"]["scenario"] == "t-intersection" and report["policy"]["scheme"] is None
    est = report["estimate"]
    assert est["n_episodes"] == BUDGET["episodes"] == ce.outcomes.size
    assert est["n_episodes_total"] == BUDGET["episodes"] + ce.n_iter * BUDGET["ce_episodes"]
    for name in OUTCOMES:
        assert est[name]["n_events"] == int(np.sum(ce.outcomes == OUTCOME_CODES[name]))
    assert report["rates"]["collision"] == est["collision"]["p"] > 0  # the reckless ego crashes
    assert report["rates"]["success_complement"] == est["success_complement"]["p"]
    assert report["ce_stop"] == ce.describe_stop() and report["warnings"] == est["warnings"]
    assert {"sigma", "rho", "max_iter", "family", "alpha", "event", "rule"} <= set(report["settings"])
    json.dumps(report, allow_nan=False)  # JSON-able as it stands


def test_final_episodes_are_the_direct_rollouts(go_run):
    # the final episodes run in the worlds after the CE iterations' of the world seed
    _, ce = go_run
    # the evaluation's default social traffic is the shipped meta-policy (and its dynamics)
    _, outcome = run_episodes(go, "t-intersection", ce.betas, subseed(0, 1), world_offset=ce.n_adaptation,
                              social=resolve_social("default", "t-intersection"), sim_options=SIM)
    np.testing.assert_array_equal(outcome, ce.outcomes)


def test_same_seed_same_report_other_seed_other_draws(go_run):
    report, ce = go_run
    again, ce2 = _evaluate(go, seed=0)
    assert _untimed(again) == _untimed(report)
    np.testing.assert_array_equal(ce2.betas, ce.betas)
    other, ce3 = _evaluate(go, seed=1)
    assert not np.array_equal(ce3.betas, ce.betas)
    assert other["estimate"] != report["estimate"]


def test_a_standing_ego_only_times_out():
    report, ce = evaluate_policy(brake, NAT, episodes=20, ce_episodes=20, max_iter=1, seed=3,
                                 scenario="t-intersection", sim_options={"time_limit": 2.0})
    np.testing.assert_array_equal(ce.outcomes, TIMEOUT)
    assert report["estimate"]["timeout"]["n_events"] == 20
    assert report["rates"]["collision"] == 0.0 and not np.any(ce.outcomes == COLLISION)


def test_write_report_files(go_run, tmp_path):
    report, ce = go_run
    path = write_report(report, ce, tmp_path / "out")
    assert path == tmp_path / "out" / "report.json"
    doc = json.loads(path.read_text())
    assert doc["files"] == ["metrics.csv", "ce_mu.png", "weights.png", "estimates.png"]
    assert all((tmp_path / "out" / f).stat().st_size > 0 for f in doc["files"])
    rows = list(csv.DictReader((tmp_path / "out" / "metrics.csv").open()))
    assert tuple(rows[0]) == METRIC_COLUMNS
    # SR first: the complement, the number the console shows, labelled as such
    assert [r["rate"] for r in rows] == ["SR", "CR", "TR", "SR_direct"]
    assert [r["outcome"] for r in rows] == ["success_complement", "collision", "timeout", "success"]
    assert rows[0]["estimator"].startswith("complement")
    assert float(rows[0]["p"]) == doc["estimate"]["success_complement"]["p"]
    assert float(rows[1]["sd"]) == pytest.approx(doc["estimate"]["collision"]["sd"])
    assert int(rows[1]["n_events"]) == doc["estimate"]["collision"]["n_events"]


def _never(obs):
    raise AssertionError("the policy ran although the input was bad")


@pytest.mark.parametrize("kw, error, match", [
    ({"episodes": 1}, InputError, "episodes"),
    ({"ce_episodes": 0}, InputError, "ce_episodes"),
    ({"max_iter": -1}, InputError, "max_iter"),
    ({"episodes": 10.5}, InputError, "episodes"),
    ({"seed": -1}, InputError, "seed"),
    ({"natural": "gauss:1,2"}, InputError, "spec"),
    ({"natural": "no/such/kde.pkl"}, MissingInputError, "not found"),
    ({"scenario": None}, InputError, "scenario"),
    ({"scenario": "highway"}, InputError, "unknown scenario"),
    ({"ego": 42}, InputError, "callable"),
    ({"ego": "no/such/ego.zip"}, InputError, "sidecar"),  # scenario given with a file
    ({"social": "no/such/social.zip"}, MissingInputError, "no such file"),
])
def test_bad_input_is_refused_before_any_episode(kw, error, match):
    args = {"ego": _never, "natural": NAT, "scenario": "t-intersection", **BUDGET, **kw}
    with pytest.raises(error, match=match):
        evaluate_policy(args.pop("ego"), args.pop("natural"), **args)


def test_scripted_reference_egos_are_evaluated_by_name():
    """--ego always-fast | scripted-careful: no file; report.json says which ego ran."""
    from isgmt_train.sim.config import SimConfig
    from isgmt_train.sim.scripted_ego import scripted_ego

    budget = dict(episodes=40, ce_episodes=20, max_iter=1, seed=3, sim_options={"time_limit": 6.0})
    fast, ce_fast = evaluate_policy("always-fast", "normal:0.0,0.5", **budget)
    assert fast["ego"] == "always-fast" and fast["ego_kind"] == "scripted"
    assert fast["policy"]["scheme"] == "always-fast" and fast["policy"]["scripted"] is True
    assert fast["scenario"] == "t-intersection"
    # the same as passing the scripted callable itself
    obj, ce_obj = evaluate_policy(scripted_ego("always-fast", SimConfig(scenario="t-intersection")),
                                  "normal:0.0,0.5", scenario="t-intersection", **budget)
    assert obj["ego_kind"] == "object" and obj["estimate"] == fast["estimate"]
    careful, ce_careful = evaluate_policy("scripted-careful", "normal:0.0,0.5", **budget)
    assert careful["policy"]["scheme"] == "scripted-careful"
    # the careful ego waits where the fast one drives on: fewer collisions on the same β draws
    crash = COLLISION  # the outcome code
    assert (ce_careful.outcomes == crash).sum() < (ce_fast.outcomes == crash).sum()


def test_sigma_natural_is_the_spread_of_p_nat():
    from isgmt_data.density import load_density
    from isgmt_train.evaluation.evaluate import proposal_sigma

    p_nat = load_density("normal:1.0,0.8")
    assert proposal_sigma("natural", p_nat) == pytest.approx(float(p_nat.std()))
    assert proposal_sigma(" Natural ", p_nat) == proposal_sigma("natural", p_nat)
    assert proposal_sigma("0.7", p_nat) == proposal_sigma(0.7, p_nat) == 0.7
    for bad in ("wide", "0", "-1", float("nan"), 0.0):
        with pytest.raises(InputError, match="--sigma must be a positive number or 'natural'"):
            proposal_sigma(bad, p_nat)
    budget = dict(episodes=20, ce_episodes=20, max_iter=1, seed=3, sim_options={"time_limit": 4.0})
    report, ce = evaluate_policy("always-fast", "normal:1.0,0.8", sigma="natural", **budget)
    assert report["settings"]["sigma"] == pytest.approx(float(p_nat.std()))
