"""BatchAgentVecEnv (SB3 on the batched core) and ConcatVecEnv (several batches, e.g. of several
tiers) against AgentVecEnv (one env after another): the same observations, rewards, dones and
infos bit for bit, action repeat and episode cuts included."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ewf_env.core.wrappers import FormationEnvFactory
from ewf_env.suite import SuiteFieldSampler
from ewf_env.training.batch_vec_env import BatchAgentVecEnv, ConcatVecEnv
from ewf_env.training.vec_env import AgentVecEnv


def _pair(factory, counts, fixed=None):
    if fixed is not None:
        return AgentVecEnv([lambda s=s: factory(s) for s in fixed]), BatchAgentVecEnv(factory, fixed)
    samplers = [SuiteFieldSampler("open", "train", n_uavs=n, stop=95_000) for n in counts]
    return AgentVecEnv([factory] * len(counts), scenario_fns=samplers), BatchAgentVecEnv(factory, samplers)


def _same_info(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        if k == "terminal_observation":
            if not np.array_equal(a[k], b[k]):
                return False
        elif a[k] != b[k]:
            return False
    return True


def _compare(factory, counts, decisions, seed=0, fixed=None, scale=1.0):
    ref, bat = _pair(factory, counts, fixed)
    assert ref.num_envs == bat.num_envs and ref.observation_space == bat.observation_space
    ref.seed(seed)
    bat.seed(seed)
    assert np.array_equal(ref.reset(), bat.reset())
    assert all(_same_info(a, b) for a, b in zip(ref.reset_infos, bat.reset_infos))
    rng = np.random.default_rng(seed)
    dones_seen = cuts = 0
    for t in range(decisions):
        act = (scale * rng.uniform(-1, 1, size=(ref.num_envs, 2))).astype(np.float32)
        o1, r1, d1, i1 = ref.step(act)
        o2, r2, d2, i2 = bat.step(act)
        assert np.array_equal(o1, o2), t
        assert np.array_equal(r1, r2) and np.array_equal(d1, d2), t
        for s, (a, b) in enumerate(zip(i1, i2)):
            assert _same_info(a, b), (t, s, {k: (a.get(k), b.get(k)) for k in set(a) | set(b) if a.get(k) != b.get(k)})
        assert all(_same_info(a, b) for a, b in zip(ref.reset_infos, bat.reset_infos))
        dones_seen += int(d1.sum())
        cuts += sum(bool(i.get("episode_cut")) for i in i1)
    assert ref.episode_seeds == bat.episode_seeds
    ref.close()
    bat.close()
    return dones_seen, cuts


def test_batched_training_env_matches_agent_vec_env_with_action_repeat():
    make = FormationEnvFactory(
        action_repeat=5, observation_frame="body", reward_profile="safety", residual_gate="threat", max_cycles=200
    )
    dones, _ = _compare(make, (5, 6, 7, 8), 120)
    assert dones >= 26  # every field ended at least once and flew a new one


def test_batched_training_env_matches_with_collisions_and_cuts():
    # absolute actions in a tight formation: UAVs collide, the others of their field are cut
    make = FormationEnvFactory(action_repeat=3, action_mode="absolute", formation_spacing=3.0, max_cycles=150)
    dones, cuts = _compare(make, (6, 8), 100, seed=1)
    assert cuts >= 2


def test_batched_training_env_matches_the_probe_and_zero_speed_scale():
    make = FormationEnvFactory(probe_target=0.5, residual_speed_scale=0.0, observation_frame="body", max_cycles=60)
    _compare(make, (5, 7), 150, seed=2)


def test_batched_eval_env_fixed_fields():
    from ewf_env.suite import suite_scenario

    make = FormationEnvFactory(action_repeat=2, max_cycles=80)
    fixed = [suite_scenario("open", s) for s in (95_100, 95_101)]
    dones, _ = _compare(make, None, 60, fixed=fixed)
    assert dones > 0


def _tier_batches(make, counts):
    return [
        BatchAgentVecEnv(make, [SuiteFieldSampler(t, "train", n_uavs=n, stop=95_000) for n in ns]) for t, ns in counts
    ]


def test_batches_of_several_tiers_side_by_side_are_each_batch_alone():
    # the tiers' obstacle ranges differ, so they cannot share a FieldBatch (train.py --tier open,medium,hard);
    # each batch alone is AgentVecEnv's bit for bit (above)
    make = FormationEnvFactory(action_repeat=5, observation_frame="body", k_neighbours=9, max_cycles=150)
    counts = [("open", (5, 6)), ("medium", (8,)), ("hard", (10,))]
    alone, joined = _tier_batches(make, counts), ConcatVecEnv(_tier_batches(make, counts))
    bounds = [0, 11, 19, 29]
    assert [p.num_envs for p in joined.parts] == [11, 8, 10] and joined.get_attr("n", [10, 11, 28]) == [6, 8, 10]
    joined.seed(3)
    for k, venv in enumerate(alone):
        venv.seed(3 + bounds[k])  # SB3's seeds run on across the parts
    assert np.array_equal(joined.reset(), np.concatenate([v.reset() for v in alone]))
    rng, dones = np.random.default_rng(3), 0
    for t in range(90):
        act = rng.uniform(-1, 1, size=(29, 2)).astype(np.float32)
        o, r, d, i = joined.step(act)
        ref = [v.step(act[a:b]) for v, a, b in zip(alone, bounds, bounds[1:])]
        assert all(np.array_equal(x, np.concatenate([y[k] for y in ref])) for k, x in enumerate((o, r, d))), t
        assert all(_same_info(a, b) for a, b in zip(i, [x for y in ref for x in y[3]])), t
        assert all(_same_info(a, b) for a, b in zip(joined.reset_infos, [x for v in alone for x in v.reset_infos]))
        dones += int(d.sum())
    assert dones >= 29 and joined.episode_seeds == [s for v in alone for s in v.episode_seeds]
    low, high = joined.observation_space.low, joined.observation_space.high  # every part's bounds joined
    assert all(np.all(low <= p.observation_space.low) and np.all(high >= p.observation_space.high) for p in alone)
    rows = joined.per_slot(lambda core: np.arange(core.E * core.N, dtype=float) + 100 * core.N)
    assert rows.shape == (29,) and rows[0] == 600 and rows[11] == 800 and rows[19] == 1000
    with pytest.raises(NotImplementedError, match="AgentVecEnv"):
        joined.env_method("render")
    other = BatchAgentVecEnv(FormationEnvFactory(k_neighbours=3), [SuiteFieldSampler("medium", "train", n_uavs=8)])
    with pytest.raises(ValueError, match="part 1's spaces differ"):
        ConcatVecEnv([alone[0], other])
    for venv in (*alone, joined, other):
        venv.close()


def test_unsupported_calls_say_what_to_use():
    make = FormationEnvFactory()
    bat = BatchAgentVecEnv(make, [SuiteFieldSampler("open", "train", n_uavs=5, stop=95_000)])
    with pytest.raises(NotImplementedError, match="AgentVecEnv"):
        bat.env_method("render")
    assert bat.get_attr("n") == [5] * 5
    bat.close()
