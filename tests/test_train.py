"""SB3 training: the AgentVecEnv adapter against SB3's VecEnv contract, the single-agent view,
seeding, residual scale 0, and a short train.py run whose model the evaluation harness loads."""

from __future__ import annotations

import importlib.util
import json
import shutil
import warnings
from functools import partial
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from ewf_env.core.formation_env import EWFFormationEnv
from ewf_env.core.wrappers import FormationEnvFactory, ZeroScaleResidual
from ewf_env.suite import SuiteFieldSampler, suite_field_seeds, suite_fields, suite_n_uavs, suite_scenario
from ewf_env.training import AgentVecEnv, SubprocAgentVecEnv

ROOT = Path(__file__).resolve().parent.parent
ZERO = np.zeros(2, dtype=np.float32)


def easy_sampler(**overrides):
    return SuiteFieldSampler("easy", "train", n_uavs=3, stop=2000, **overrides)


def small_venv(k=2, max_cycles=40, residual_scale=None, scenario_fns=None):
    factory = FormationEnvFactory(residual_scale, max_cycles=max_cycles)
    return AgentVecEnv([factory] * k, scenario_fns=scenario_fns or easy_sampler())


def collision_scenario(obstacles=((2.0, 15.0, 1.5),)):
    """3 UAVs; uav_1 starts 0.5 m from an obstacle's surface and touches it within a step or two."""
    return dict(
        start_positions=[[0, 0], [0, 15], [0, -15]],
        goal=[500, 0],
        obstacles=[list(o) for o in obstacles],
        max_cycles=50,
        d_safe_obstacle=5.0,
        d_sense_obstacle=20.0,
    )


# -- suite fields with a fixed N --------------------------------------------------------------------
def test_suite_n_uavs_matches_the_generator():
    for tier in ("easy", "medium", "hard"):
        for seed in [0, 1, 2, 17, 99_999, 100_000, 100_500]:
            assert suite_n_uavs(tier, seed) == len(suite_scenario(tier, seed)["start_positions"])


def test_suite_fields_force_n_by_skipping_seeds():
    seeds = suite_field_seeds("hard", "train", 10, n=3, start=90_000)
    assert len(seeds) == 3 and all(s >= 90_000 for s in seeds) and seeds == sorted(seeds)
    fields = suite_fields("hard", "train", 10, n=3, start=90_000)
    assert [f["name"] for f in fields] == [f"hard_{s}" for s in seeds]
    assert all(len(f["start_positions"]) == 10 for f in fields)
    assert fields[0] == suite_scenario("hard", seeds[0])  # the suite's own field, unchanged
    sampler = SuiteFieldSampler("hard", "train", n_uavs=10, stop=90_000)
    drawn = [sampler.field_seed(s) for s in range(20)]
    assert all(0 <= s < 90_000 and suite_n_uavs("hard", s) == 10 for s in drawn)
    assert drawn == [sampler.field_seed(s) for s in range(20)]  # reproducible
    with pytest.raises(ValueError, match="never occurs"):
        SuiteFieldSampler("hard", n_uavs=3)
    with pytest.raises(ValueError, match="not inside split"):
        SuiteFieldSampler("hard", "train", stop=100_500)


# -- the adapter's contract -------------------------------------------------------------------------
def test_adapter_shapes_dtypes_and_reset_contract():
    venv = small_venv()
    assert venv.num_envs == 6 and venv.offsets == [0, 3, 6]
    assert venv.observation_space.shape == (77,) and venv.action_space.shape == (2,)
    assert venv.render_mode is None
    venv.seed(3)
    obs = venv.reset()
    assert isinstance(obs, np.ndarray)  # obs only, as DummyVecEnv
    assert obs.shape == (6, 77) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    assert len(venv.reset_infos) == 6 and venv._seeds == [None] * 6  # seeds used once
    obs2, rew, done, infos = venv.step(np.zeros((6, 2), dtype=np.float32))
    assert obs2.shape == (6, 77) and obs2.dtype == np.float32
    assert rew.shape == (6,) and rew.dtype == np.float32
    assert done.shape == (6,) and done.dtype == bool and not done.any()
    assert len(infos) == 6 and all(i["TimeLimit.truncated"] is False and "reward_terms" in i for i in infos)
    assert venv.slot(4) == (1, "uav_1")
    venv.close()


def test_time_limit_truncation_terminal_observation_and_auto_reset():
    sc = suite_scenario("easy", suite_field_seeds("easy", "train", 3, n=1)[0])
    factory = FormationEnvFactory(max_cycles=5)
    venv = AgentVecEnv([partial(factory, sc)])
    ref = factory(sc)
    venv.seed(11)
    obs = venv.reset()
    ref_obs, _ = ref.reset(seed=11)
    assert np.array_equal(obs, np.stack([ref_obs[a] for a in ref.possible_agents]))
    for t in range(5):
        obs, rew, done, infos = venv.step(np.zeros((3, 2), dtype=np.float32))
        ref_obs, ref_rew, _, _, _ = ref.step({a: ZERO for a in ref.agents})
        assert np.allclose(rew, [ref_rew[a] for a in ref.possible_agents])
        if t < 4:
            assert not done.any() and np.array_equal(obs, np.stack([ref_obs[a] for a in ref.possible_agents]))
    assert done.all()
    for j, a in enumerate(ref.possible_agents):
        assert infos[j]["TimeLimit.truncated"] is True and infos[j]["episode_cut"] is False
        assert np.array_equal(infos[j]["terminal_observation"], ref_obs[a])
        assert infos[j]["is_success"] is False
    reset_obs, _ = ref.reset()  # auto-reset passes no seed
    assert np.array_equal(obs, np.stack([reset_obs[a] for a in ref.possible_agents]))
    obs, _, done, _ = venv.step(np.zeros((3, 2), dtype=np.float32))
    assert not done.any()  # a new episode runs


def test_collision_ends_the_whole_env_episode():
    factory = FormationEnvFactory()
    venv = VecMonitor(AgentVecEnv([partial(factory, collision_scenario()), partial(factory, collision_scenario(()))]))
    venv.seed(0)
    venv.reset()
    for _ in range(5):
        _, rew, done, infos = venv.step(np.zeros((6, 2), dtype=np.float32))
        if done.any():
            break
    assert done.tolist() == [True, True, True, False, False, False]  # the other env flies on
    collided, cut = infos[1], (infos[0], infos[2])
    assert collided["collided_with"] == ["obstacle_0"] and collided["TimeLimit.truncated"] is False
    assert collided["episode_cut"] is False and rew[1] < -99  # a true terminal: no bootstrap
    for info in cut:  # the survivors are truncated: SB3 bootstraps from terminal_observation
        assert info["TimeLimit.truncated"] is True and info["episode_cut"] is True
        assert "terminal_observation" in info and info["is_success"] is False
        assert info["episode"]["l"] == collided["episode"]["l"]  # VecMonitor: one episode per slot
    assert all("terminal_observation" not in i for i in infos[3:])
    obs, _, done, _ = venv.step(np.zeros((6, 2), dtype=np.float32))
    assert not done[3:].any() and np.isfinite(obs).all()  # the env was reset with all its agents


def test_new_field_every_episode_and_fixed_n_is_enforced():
    venv = small_venv(k=1, max_cycles=3)
    venv.seed(5)
    venv.reset()
    seen = [venv.episode_seeds[0]]
    for _ in range(6):
        venv.step(np.zeros((3, 2), dtype=np.float32))
        seen.append(venv.episode_seeds[0])
    assert len(set(seen)) == 3  # two auto-resets, each a new episode seed (and field)
    again = small_venv(k=1, max_cycles=3)
    again.seed(5)
    again.reset()
    assert again.episode_seeds[0] == seen[0]

    three, four = suite_fields("easy", "train", 3, n=1)[0], suite_fields("easy", "train", 4, n=1)[0]
    bad = AgentVecEnv([FormationEnvFactory(max_cycles=3)], scenario_fns=lambda s: three if s == 0 else four)
    with pytest.raises(ValueError, match="num_envs is fixed"):
        bad.reset()
    with pytest.raises(ValueError, match="identical per-agent spaces"):
        AgentVecEnv(
            [FormationEnvFactory(), FormationEnvFactory(k_obstacles=2)], scenario_fns=[easy_sampler(), easy_sampler()]
        )


def test_field_stream_flies_the_field_stream_of_the_sb3_adapter():
    """FieldStream (one ParallelEnv, for RLlib/TorchRL) draws the same episode seeds and fields as AgentVecEnv."""
    from pettingzoo.test import parallel_api_test

    from ewf_env.core.wrappers import FieldStream

    venv = small_venv(k=1, max_cycles=3)
    venv.seed(5)
    first = venv.reset()
    stream = FieldStream(FormationEnvFactory(max_cycles=3), easy_sampler())
    obs, _ = stream.reset(seed=5)
    assert stream.episode_seed == venv.episode_seeds[0]
    np.testing.assert_array_equal(np.stack([obs[a] for a in stream.possible_agents]), first)
    seeds = {stream.episode_seed}
    for _ in range(2):
        while stream.agents:
            stream.step({a: ZERO for a in stream.agents})
        stream.reset()
        seeds.add(stream.episode_seed)
    assert len(seeds) == 3
    parallel_api_test(stream, num_cycles=5)
    three, four = suite_fields("easy", "train", 3, n=1)[0], suite_fields("easy", "train", 4, n=1)[0]
    bad = FieldStream(FormationEnvFactory(max_cycles=3), lambda s: three if s == 0 else four)
    with pytest.raises(ValueError, match="fixed-N stream"):
        bad.reset(seed=0)
    assert bad.agents == []  # the old field stays (never reset), the new one was closed


def test_get_attr_set_attr_env_method_env_is_wrapped():
    venv = small_venv(residual_scale=0.0)
    assert venv.get_attr("max_cycles") == [40] * 6
    assert venv.get_attr("n", indices=[0, 5]) == [3, 3]
    assert venv.env_is_wrapped(ZeroScaleResidual) == [True] * 6
    assert venv.has_attr("layout") and not venv.has_attr("no_such_attribute")
    venv.set_attr("max_cycles", 2, indices=[4])  # env 1 only, and kept for its future fields
    assert venv.get_attr("max_cycles") == [40] * 3 + [2] * 3
    venv.reset()
    states = venv.env_method("state", indices=[0, 1, 3])
    assert len(states) == 3 and states[0] is states[1] and states[0].shape == (3 * 6 + 3,)
    for _ in range(2):
        _, _, done, _ = venv.step(np.zeros((6, 2), dtype=np.float32))
    assert done.tolist() == [False] * 3 + [True] * 3
    assert venv.get_attr("max_cycles") == [40] * 3 + [2] * 3  # re-applied to the rebuilt env


@pytest.mark.parametrize("in_main", [False, True])
def test_subprocess_vec_env_matches_in_process(in_main):
    sampler = easy_sampler()
    factory = FormationEnvFactory(max_cycles=8)
    local = AgentVecEnv([factory] * 2, scenario_fns=sampler)
    remote = SubprocAgentVecEnv(
        [partial(AgentVecEnv, [factory], scenario_fns=sampler) for _ in range(2)], in_main=in_main
    )
    assert len(remote.processes) == (1 if in_main else 2)
    try:
        assert remote.num_envs == local.num_envs == 6
        assert remote.get_attr("max_cycles", indices=[0, 5]) == [8, 8]
        for v in (local, remote):
            v.seed(7)
        assert np.array_equal(local.reset(), remote.reset())
        rng = np.random.default_rng(0)
        for _ in range(12):  # past one auto-reset
            act = rng.uniform(-1, 1, size=(6, 2)).astype(np.float32)
            a, b = local.step(act), remote.step(act)
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
            assert [sorted(i) for i in a[3]] == [sorted(i) for i in b[3]]
        assert remote.env_method("state", indices=[3])[0].shape == (21,)
        assert remote.reset_infos == local.reset_infos
        for slot in (0, 5):  # a failing call in a worker and in this process
            with pytest.raises(RuntimeError, match="worker failed"):
                remote.env_method("no_such_method", indices=[slot])
    finally:
        remote.close()
        local.close()


# -- seeding and the expert ------------------------------------------------------------------------
def _ppo_params(seed: int) -> list[np.ndarray]:
    venv = VecNormalize(VecMonitor(small_venv(max_cycles=30)))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=32,
        batch_size=64,
        n_epochs=2,
        seed=seed,
        device="cpu",
        policy_kwargs=dict(net_arch=[16], log_std_init=-1.5),
    )
    model.learn(256)
    params = [p.detach().numpy().copy() for p in model.policy.parameters()]
    venv.close()
    return params


def test_ppo_seed_gives_bit_identical_parameters():
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a, b, c = _ppo_params(0), _ppo_params(0), _ppo_params(1)
    finally:
        torch.set_num_threads(threads)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_residual_scale_zero_flies_the_expert_exactly():
    sc = suite_scenario("hard", 3)
    venv = AgentVecEnv([partial(FormationEnvFactory(0.0, max_cycles=300), sc)])
    ref = EWFFormationEnv(sc, max_cycles=300)
    venv.seed(0)
    venv.reset()
    ref.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(299):  # step 300 would end the episode and reset
        venv.step(rng.uniform(-1, 1, size=(venv.num_envs, 2)).astype(np.float32))
        ref.step({a: ZERO for a in ref.agents})
        assert np.array_equal(venv.envs[0].unwrapped.field.position, ref.field.position)


# -- the single-agent view --------------------------------------------------------------------------
def test_single_agent_view_passes_check_env_and_is_registered():
    import gymnasium
    from stable_baselines3.common.env_checker import check_env

    from ewf_env.core.single_agent import SingleUAVEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(SingleUAVEnv(suite_fields("easy", "train", 3, n=1)[0], max_cycles=30))
        check_env(SingleUAVEnv(scenario_fn=easy_sampler(), learner=2, max_cycles=30))
    env = gymnasium.make("ewf_env.core.single_agent:ewf/SingleUAV-v0", scenario="paper", max_cycles=20)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (81,) and obs.dtype == np.float32
    steps, done = 0, False
    while not done:
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        steps, done = steps + 1, term or trunc
    assert steps == 20 and trunc and isinstance(rew, float)
    env.close()
    # the other UAVs fly the expert: a zero action reproduces the expert run of the parallel env
    single = SingleUAVEnv("paper", max_cycles=50)
    ref = EWFFormationEnv("paper", max_cycles=50)
    single.reset(seed=1)
    ref.reset(seed=1)
    for _ in range(50):
        single.step(ZERO)
        ref.step({a: ZERO for a in ref.agents})
    assert np.array_equal(single.unwrapped_parallel.field.position, ref.field.position)
    # and with residual_scale=0 any action does
    zero = SingleUAVEnv("paper", max_cycles=50, residual_scale=0.0)
    zero.reset(seed=1)
    for _ in range(50):
        zero.step(zero.action_space.sample())
    assert np.array_equal(zero.unwrapped_parallel.field.position, ref.field.position)


# -- train.py --------------------------------------------------------------------------------------
def _train_module():
    spec = importlib.util.spec_from_file_location("train_script", ROOT / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_help(capsys):
    with pytest.raises(SystemExit) as exc:
        _train_module().main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--algo", "--residual-scale", "--subproc", "--resume", "--config", "--eval-freq", "--n-uavs"):
        assert flag in text


def test_reward_flag_reaches_the_envs_and_names_bad_weights(tmp_path, capsys):
    train = _train_module()
    args = train.parse_args(["--reward", "w_obstacle_safety=1.5, w_collision=200", "--out", str(tmp_path)])
    assert args.reward == {"w_obstacle_safety": 1.5, "w_collision": 200.0}

    env = FormationEnvFactory(**train.env_overrides(args))("hard_example")
    assert env.scenario.w_obstacle_safety == 1.5 and env.scenario.w_collision == 200.0
    assert env.scenario.w_uav_safety == EWFFormationEnv("hard_example").scenario.w_uav_safety  # unset: default
    env.close()
    # a saved config.json stores the dict; --config reads it back
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"reward": {"w_goal": 3}}))
    assert train.parse_args(["--config", str(cfg)]).reward == {"w_goal": 3.0}
    for bad, words in (
        ("w_bogus=1", "unknown reward weight 'w_bogus'"),
        ("w_goal", "not NAME=VALUE"),
        ("w_goal=-1", "w_goal must be a finite number >= 0"),
        ("w_goal=nan", "finite"),
    ):
        with pytest.raises(SystemExit):
            train.parse_args(["--reward", bad])
        assert words in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:rich is experimental")  # SB3's progress bar through tqdm.rich
def test_train_short_run_and_the_harness_loads_it(tmp_path):
    from baselines.learned import ResidualModelPolicy
    from ewf_env.analysis.rollout import run_episode

    out = tmp_path / "run"
    train = _train_module()
    argv = [
        "--tier",
        "easy",
        "--n-uavs",
        "3",
        "--max-cycles",
        "60",
        "--envs",
        "2",
        "--timesteps",
        "2000",
        "--n-steps",
        "64",
        "--batch-size",
        "128",
        "--n-epochs",
        "2",
        "--eval-freq",
        "900",
        "--eval-episodes",
        "2",
        "--checkpoint-freq",
        "1200",
        "--residual-scale",
        "0.5",
        "--seed",
        "3",
        "--out",
        str(out),
        "--verbose",
        "0",
    ]
    assert train.main(argv) == 0
    for name in (
        "model.json",
        "model.safetensors",
        "model.zip",
        "vecnormalize.pkl",
        "vecnormalize.json",
        "config.json",
        "summary.json",
        "learning_curve.png",
        "diagnostics.png",
        "log/progress.csv",
        "eval/evaluations.npz",
        "train.monitor.csv",
        "best/model.json",
        "best/model.safetensors",
        "best/model.zip",
        "best/vecnormalize.pkl",
        "best/vecnormalize.json",
        "best/config.json",
    ):
        assert (out / name).exists(), name
    ckpts = list((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert ckpts and all(p.with_suffix(".json").exists() and p.with_suffix(".safetensors").exists() for p in ckpts)
    assert list((out / "tb").iterdir())
    ckpt_stats = sorted((out / "checkpoints").glob("ppo_vecnormalize_*_steps.pkl"))
    assert ckpt_stats and all(p.with_suffix(".json").exists() for p in ckpt_stats)
    from ewf_env.training.config import TrainConfig
    from ewf_env.training.stats import read_json, read_pickle

    for folder in (out, out / "best"):  # the JSON holds the pickle's statistics
        pickled = read_pickle(folder / "vecnormalize.pkl", warn=False)
        assert read_json(folder / "vecnormalize.json").to_dict() == pickled.to_dict()
    assert TrainConfig.from_json(out / "config.json") == train.parse_args(argv)  # config.json round-trips
    config = json.loads((out / "config.json").read_text())
    assert list(config)[-2:] == ["observation", "resolved"] and config["observation"]["observation_frame"] == "inertial"
    assert config["residual_scale"] == 0.5 and config["resolved"]["residual_speed_scale"] == 1.0
    assert all(s >= 90_000 for s in config["resolved"]["validation_seeds"])  # never the test split
    assert json.loads((out / "summary.json").read_text())["agent_steps_per_s"] > 0

    # the harness's way: a default residual env (scales pi/4, 2) and the saved folder
    env = EWFFormationEnv(suite_fields("easy", "train", 3, n=1, start=95_000)[0], max_cycles=60)
    policy = ResidualModelPolicy(env, out / "model.zip")
    assert policy.normaliser is not None and np.allclose(policy.action_gain, 0.5)
    traj = run_episode(env, policy.act, seed=0)
    assert traj.steps == 60 and np.isfinite(traj.position).all()
    assert ResidualModelPolicy(env, out / "best").normaliser is not None

    # a model trained with --residual-scale 0 flies exactly the expert in the harness's env
    zero = tmp_path / "zero"
    shutil.copytree(out, zero, ignore=shutil.ignore_patterns("tb", "checkpoints"))
    config["resolved"].update(residual_heading_scale=0.0, residual_speed_scale=0.0)
    (zero / "config.json").write_text(json.dumps(config))
    obs, _ = env.reset(seed=0)
    assert not np.abs(ResidualModelPolicy(env, zero).act(obs)["uav_0"]).any()

    # --config replays the saved configuration; --resume RUN continues it with its own options
    args = train.parse_args(["--config", str(out / "config.json"), "--out", str(tmp_path / "again")])
    assert args.n_uavs == [3] and args.residual_scale == 0.5 and args.net_arch == [128, 128] and args.seed == 3
    resumed = train.parse_args(["--resume", str(out), "--timesteps", "3000"])
    assert resumed.out == out and resumed.to_dict() == {**args.to_dict(), "out": str(out), "config": None,
                                                        "resume": str(out), "timesteps": 3000}  # fmt: skip
    record = (out / "config.json").read_bytes()
    done = json.loads((out / "model.json").read_text())["num_timesteps"]
    assert train.main(["--resume", str(out), "--timesteps", str(done), "--no-progress-bar"]) == 2  # nothing left
    assert train.main(["--resume", str(out), "--timesteps", "4000", "--no-progress-bar", "--verbose", "0"]) == 0
    assert (out / "config.json").read_bytes() == record  # the run's record is kept
    assert json.loads((out / f"config_from{done}.json").read_text())["timesteps"] == 4000
    assert json.loads((out / "model.json").read_text())["num_timesteps"] >= 4000
    assert (out / f"summary_from{done}.json").exists()
    assert list(out.glob("train_from*.monitor.csv")) and list(out.glob("eval_from*/evaluations.npz"))


SHIPPED = Path(__file__).resolve().parent.parent / "assets" / "models" / "ppo_hard_n10_s0" / "model"


SHIPPED_MODELS = sorted(p.with_suffix("") for p in (ROOT / "assets" / "models").glob("*/model.json"))


@pytest.mark.parametrize("shipped", SHIPPED_MODELS, ids=[p.parent.name for p in SHIPPED_MODELS])
def test_shipped_model_flies_a_hard_field(shipped):
    from baselines.learned import ResidualModelPolicy, model_env

    env = model_env("hard_example", shipped)  # with the observation fields the model was trained on
    policy = ResidualModelPolicy(env, shipped)
    assert policy.normaliser is not None
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        if not env.agents:
            break
        actions = policy.act({a: obs[a] for a in env.agents})
        assert all(np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0) for a in actions.values())
        obs, *_ = env.step(actions)
    assert env.field.t > 0
    env.close()


RECOMMENDED = ROOT / "assets" / "models" / "recommended"


def test_recommended_model_flies_the_paper_scenario_keeping_every_safety_range():
    from baselines.learned import ResidualModelPolicy, model_env, model_observation
    from baselines.metrics import episode_metrics
    from ewf_env.analysis.rollout import run_episode

    obs_cfg = model_observation(RECOMMENDED)
    assert {"observation_frame", "k_neighbours", "k_obstacles", "n_rays", "residual_gate"} <= set(obs_cfg)
    env = model_env("paper", RECOMMENDED)  # 5 UAVs: neighbour slots beyond 4 are padding
    assert env.scenario.neighbours == obs_cfg["k_neighbours"] > env.n - 1
    policy = ResidualModelPolicy(env, RECOMMENDED)
    m = episode_metrics(run_episode(env, policy.act, seed=0), env.scenario)
    env.close()
    assert not m["collision"] and not m["violation"] and m["goal"], m
    # an env built without the model's fields is refused, naming the field
    with pytest.raises(ValueError, match="observation_frame|k_neighbours|k_obstacles"):
        ResidualModelPolicy(EWFFormationEnv("paper"), RECOMMENDED)


# -- action repeat ----------------------------------------------------------------------------------
def _random_actions(env, rng):
    return {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}


def test_action_repeat_is_k_env_steps_with_summed_rewards():
    from ewf_env.core.wrappers import ActionRepeat

    assert isinstance(FormationEnvFactory()("paper"), EWFFormationEnv)  # repeat 1: the env itself
    held = FormationEnvFactory(action_repeat=3)("paper")
    assert isinstance(held, ActionRepeat)
    ref = EWFFormationEnv("paper")
    held.reset(seed=4)
    ref.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        act = _random_actions(ref, rng)
        obs, rew, terms, truncs, infos = held.step(act)
        total = dict.fromkeys(act, 0.0)
        term_sum = {a: None for a in act}
        for _ in range(3):
            r_obs, r_rew, r_terms, r_truncs, r_infos = ref.step(act)
            for a in act:
                total[a] += r_rew[a]
                t = r_infos[a]["reward_terms"]
                term_sum[a] = dict(t) if term_sum[a] is None else {k: term_sum[a][k] + v for k, v in t.items()}
        assert held.unwrapped.field.t == ref.field.t
        for a in act:
            np.testing.assert_array_equal(obs[a], r_obs[a])
            assert rew[a] == pytest.approx(total[a], rel=1e-12, abs=1e-12)
            assert infos[a]["reward_terms"] == pytest.approx(term_sum[a], rel=1e-12, abs=1e-12)
            assert sum(infos[a]["reward_terms"].values()) == pytest.approx(rew[a], rel=1e-9, abs=1e-9)
            assert terms[a] == r_terms[a] and truncs[a] == r_truncs[a]
    with pytest.raises(ValueError, match="action_repeat must be an integer >= 1"):
        FormationEnvFactory(action_repeat=0)


def test_action_repeat_stops_in_the_step_an_agent_leaves():
    env = FormationEnvFactory(action_repeat=50)(collision_scenario())
    env.reset(seed=0)
    obs, rew, terms, truncs, infos = env.step({a: ZERO for a in env.agents})
    t = env.unwrapped.field.t
    assert 1 <= t < 50 and terms["uav_1"] and infos["uav_1"]["collided_with"]  # stopped at the touch
    assert set(obs) == set(rew) == {"uav_0", "uav_1", "uav_2"} and "uav_1" not in env.agents
    # the same touch, step by step
    ref = EWFFormationEnv(collision_scenario())
    ref.reset(seed=0)
    steps = 0
    while "uav_1" in ref.agents:
        ref.step({a: ZERO for a in ref.agents})
        steps += 1
    assert steps == t


def test_residual_loader_holds_actions_like_training(tmp_path):
    from baselines.learned import ResidualModelPolicy

    folder = tmp_path / "held"
    shutil.copytree(SHIPPED.parent, folder)
    config = json.loads((folder / "config.json").read_text())
    config["action_repeat"] = 4
    (folder / "config.json").write_text(json.dumps(config))
    env = EWFFormationEnv("hard_example")
    held, free = ResidualModelPolicy(env, folder), ResidualModelPolicy(env, SHIPPED)
    assert held.action_repeat == 4 and free.action_repeat == 1
    obs, _ = env.reset(seed=0)
    for t in range(9):
        a_held, a_free = held.act(obs), free.act(obs)
        if t % 4 == 0:
            first = a_held
            assert all(np.array_equal(a_held[a], a_free[a]) for a in obs)  # a decision step: the model's action
        else:
            assert all(np.array_equal(a_held[a], first[a]) for a in obs)  # held
        obs, *_ = env.step(a_held)
    assert not all(np.array_equal(free.act(obs)[a], first[a]) for a in obs)  # the model would have changed it
    env.close()


@pytest.mark.filterwarnings("ignore:rich is experimental")
def test_train_with_action_repeat_records_it(tmp_path):
    out = tmp_path / "rep"
    argv = [
        "--tier",
        "easy",
        "--n-uavs",
        "3",
        "--max-cycles",
        "60",
        "--envs",
        "2",
        "--timesteps",
        "300",
        "--n-steps",
        "32",
        "--batch-size",
        "64",
        "--n-epochs",
        "1",
        "--eval-freq",
        "0",
        "--checkpoint-freq",
        "0",
        "--action-repeat",
        "3",
        "--out",
        str(out),
        "--verbose",
        "0",
        "--no-progress-bar",
    ]
    assert _train_module().main(argv) == 0
    assert json.loads((out / "config.json").read_text())["action_repeat"] == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["action_repeat"] == 3
    assert summary["simulated_agent_steps_per_s"] == pytest.approx(3 * summary["agent_steps_per_s"])


def test_use_sde_trains_logs_the_flown_noise_and_rejects_what_it_cannot_do(tmp_path, capsys):
    out = tmp_path / "sde"
    argv = ["--tier", "easy", "--n-uavs", "3", "--max-cycles", "60", "--envs", "2", "--timesteps", "300",
            "--n-steps", "32", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "0", "--checkpoint-freq", "0",
            "--use-sde", "--sde-sample-freq", "4", "--log-std-init", "-3", "--out", str(out), "--verbose", "0",
            "--no-progress-bar"]  # fmt: skip
    assert _train_module().main(argv) == 0
    from ewf_env.training.diagnostics import read_progress

    log = read_progress(out / "log" / "progress.csv")
    noise, weight_std = log["residual/noise_std"], log["train/std"]
    assert np.all(np.isfinite(noise)) and np.all(noise > 0)
    # gSDE's action noise is its weight std times the size of the policy's latent features: far apart
    assert np.nanmax(weight_std) < 0.1 < np.nanmin(noise)
    assert json.loads((out / "config.json").read_text())["resolved"]["algo_kwargs"]["use_sde"] is True
    for bad, message in (
        (["--use-sde", "--algo", "sac"], "--use-sde: gSDE is wired for PPO"),
        (["--use-sde", "--backend", "rllib"], "--use-sde: gSDE is wired for PPO"),
        (["--sde-sample-freq", "0"], "--sde-sample-freq must be -1"),
    ):
        with pytest.raises(SystemExit):
            _train_module().main([*bad, "--out", str(tmp_path / "bad")])
        assert message in capsys.readouterr().err
