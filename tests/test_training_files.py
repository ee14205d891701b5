"""train.py's configuration (TrainConfig <-> config.json), the JSON VecNormalize statistics and
their loader's errors, and the install hint when torch / Stable-Baselines3 are missing."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import shutil
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from ewf_env.training.config import JSON_EXTRAS, TrainConfig, parse, parse_args
from ewf_env.training.files import UntrustedFileError
from ewf_env.training.optional import missing_train_extra, require_train, train_extra
from ewf_env.training.stats import NormalizationStats, read_json, read_pickle, read_stats

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted(p.parent for p in (ROOT / "assets" / "models").glob("*/model.json"))
HARD_MODEL = ROOT / "assets" / "models" / "ppo_hard_n10_s0"  # the default (inertial) layout: hard_example fits


def _train_module():
    spec = importlib.util.spec_from_file_location("train_script", ROOT / "train.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# -- TrainConfig ------------------------------------------------------------------------------------
ARGVS = [
    [],
    [
        "--tier",
        "open",
        "--n-uavs",
        "5,6,7",
        "--reward",
        "w_goal=2, w_collision=200",
        "--time-budget",
        "2.5",
        "--observation-frame",
        "body",
        "--residual-gate",
        "threat",
        "--no-norm-reward",
        "--k-neighbours",
        "9",
    ],
    [
        "--algo",
        "sac",
        "--resume",
        "runs/x/checkpoints/sac_100_steps.zip",
        "--out",
        "/tmp/somewhere",
        "--net-arch",
        "64",
        "--target-kl",
        "0.02",
        "--no-progress-bar",
        "--max-cycles",
        "300",
    ],
]


@pytest.mark.parametrize("argv", ARGVS, ids=["defaults", "env-options", "sac-resume"])
def test_config_round_trips_through_config_json(tmp_path, argv):
    cfg = TrainConfig.from_args(parse(argv))
    assert cfg == parse_args(argv)
    path = cfg.to_json(tmp_path / "config.json", observation={"n_rays": 32}, resolved={"num_envs": 3})
    back = TrainConfig.from_json(path)
    assert back == cfg and back.to_dict() == cfg.to_dict()
    saved = json.loads(path.read_text())
    assert list(saved)[-2:] == ["observation", "resolved"] and saved["observation"] == {"n_rays": 32}
    # --config replays it; a saved configuration neither chains nor resumes again
    again = parse_args(["--config", str(path)])
    assert again.to_dict() == {**cfg.to_dict(), "config": str(path), "resume": None}


def test_config_fields_are_the_keys_of_a_shipped_config_json():
    shipped = json.loads((ROOT / "assets" / "models" / "recommended" / "config.json").read_text())
    options = [k for k in shipped if k not in JSON_EXTRAS]  # "flight" too, where it is shielded
    assert list(TrainConfig().to_dict()) == options  # same keys, same order
    cfg = TrainConfig.from_json(ROOT / "assets" / "models" / "recommended" / "config.json")
    assert cfg.tier == "open,medium,hard" and cfg.observation_frame == "body" and len(cfg.n_uavs) == cfg.envs == 18
    # an older config (fewer keys: those added since take their defaults) reads too
    older = ROOT / "assets" / "models" / "open_dagger_s0" / "config.json"
    assert "teacher_lr_end" not in json.loads(older.read_text())
    assert TrainConfig.from_json(older).n_uavs == [5, 6, 7, 8, 9, 10]
    for folder in MODELS:
        assert set(TrainConfig.from_json(folder / "config.json").tier.split(",")) <= {"hard", "open", "medium"}


def test_config_parts_nest_the_options_and_a_config_may_be_written_by_part(tmp_path):
    from ewf_env.training.config import PART_OF, PARTS, build_parser, options

    assert len(options()) == len(PART_OF) == sum(len(dataclasses.fields(c)) for c in PARTS.values())
    cfg = TrainConfig(gamma=0.9, algorithm={"n_epochs": 3}, env={"tier": "open"})
    assert cfg.algorithm.gamma == cfg.gamma == 0.9 and cfg.n_epochs == 3 and cfg.env.tier == "open"
    cfg.seed = 7
    assert cfg.run.seed == 7 and TrainConfig.from_dict(cfg.to_dict()) == cfg
    # a config file by part replays like the flat one, through --config as through from_json
    nested: dict = {}
    for name, value in cfg.to_dict().items():
        nested.setdefault(PART_OF[name], {})[name] = value
    path = tmp_path / "nested.json"
    path.write_text(json.dumps(nested))
    assert TrainConfig.from_json(path) == cfg
    assert parse_args(["--config", str(path)]).to_dict() == {**cfg.to_dict(), "config": str(path), "resume": None}
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['gama'\] in part 'algorithm'"):
        TrainConfig(algorithm={"gama": 0.9})
    # --help lists each part's options under its own heading
    groups = {g.title.split(":")[0]: [a.dest for a in g._group_actions] for g in build_parser()._action_groups}
    for part, cls in PARTS.items():
        assert groups[part] == [f.name for f in dataclasses.fields(cls)]


def test_config_defaults_and_checks():
    cfg = TrainConfig()
    assert cfg.out == Path("runs/ppo_hard_s0") and cfg.batch_size == 1024 and cfg.learning_rate == 3e-4
    assert TrainConfig(algo="sac").batch_size == 256
    assert TrainConfig(n_uavs="8, 12", net_arch="[64,64]").n_uavs == [8, 12]
    for bad, words in (
        ({"envs": 0}, "--envs must be in [1, 4,096], got 0"),
        ({"tier": "nope"}, "--tier"),
        ({"reward": "w_bogus=1"}, "unknown reward weight"),
        ({"timesteps": "many"}, "--timesteps"),
        ({"progress_bar": "yes"}, "true or false"),
        ({"residual_scale": 5}, "[0, 4]"),
    ):
        with pytest.raises(ValueError, match=words.replace("[", r"\[")):
            TrainConfig(**bad)
    with pytest.raises(ValueError, match=r"cfg.json: unknown option\(s\) \['bogus'\]"):
        TrainConfig.from_dict({"bogus": 1}, "cfg.json")


def test_sac_entropy_coefficient_starts_where_asked():
    pytest.importorskip("torch")
    from ewf_env.training.algo import algo_kwargs

    assert algo_kwargs(TrainConfig(algo="sac"))["ent_coef"] == "auto_1"  # SB3's "auto": tuned from 1
    assert algo_kwargs(TrainConfig(algo="sac", sac_ent_coef_init=0.02))["ent_coef"] == "auto_0.02"
    with pytest.raises(ValueError, match=r"--sac-ent-coef-init must be in \(0, 10\]"):
        TrainConfig(algo="sac", sac_ent_coef_init=0)


def test_every_numeric_option_has_a_range_and_bad_values_are_usage_errors(capsys):
    from ewf_env.training.config import RANGES, options

    numeric = {f.name for f in options() if str(f.type).split(" |")[0] in ("int", "float", "list[int]")}
    assert numeric == set(RANGES)
    cases = 0
    for name, (lo, hi, *open_) in RANGES.items():
        flag = "--" + name.replace("_", "-")
        below = lo if open_ else lo - 1
        for value in (below, hi * 10 + 1, "nan", "inf", "-inf", "many", "", "1e400", "0x10"):
            if name == "sde_sample_freq" and value == below:
                value = -2
            if name == "net_arch" and value == "":
                continue  # no hidden layer: a linear policy, allowed
            with pytest.raises(SystemExit) as exit_:
                parse_args([flag, str(value)])
            err = capsys.readouterr().err
            assert exit_.value.code == 2 and flag in err and "Traceback" not in err, (flag, value, err)
            cases += 1
    assert cases >= 300


def test_config_file_errors_name_the_file(tmp_path, capsys):
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ValueError, match="broken.json: not a JSON file"):
        TrainConfig.from_json(broken)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        TrainConfig.from_json(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"envs": 0}))
    for path, words in (
        (broken, "broken.json: not a JSON file"),
        (bad, "--envs must be in [1, 4,096]"),
        (tmp_path / "missing.json", "missing.json"),
    ):
        with pytest.raises(SystemExit):
            parse_args(["--config", str(path)])
        assert words in capsys.readouterr().err


# -- JSON statistics --------------------------------------------------------------------------------
@pytest.mark.parametrize("folder", MODELS, ids=[p.name for p in MODELS])
def test_shipped_models_are_safe_files_only(folder):
    """Nothing shipped unpickles: model.json + model.safetensors, vecnormalize.json, config.json."""
    assert not list(folder.glob("*.zip")) and not list(folder.glob("*.pkl"))
    pytest.importorskip("safetensors")
    from ewf_env.training.policy_file import PolicyFile

    pf = PolicyFile(folder / "model")
    assert pf.spec["observation_size"] == read_json(folder / "vecnormalize.json").obs_mean.size
    assert pf.spec["algo"] == json.loads((folder / "config.json").read_text())["algo"]


def test_statistics_match_vecnormalize_bit_for_bit_and_rebuild_it(tmp_path):
    pytest.importorskip("stable_baselines3")
    import gymnasium
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ewf_env.training.stats import load_vecnormalize, save_vecnormalize

    venv = VecNormalize(DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")] * 2), gamma=0.97, clip_obs=5.0)
    venv.seed(0)
    venv.reset()
    for _ in range(50):
        venv.step(np.random.default_rng(1).uniform(-2, 2, size=(2, 1)).astype(np.float32))
    pkl, js = save_vecnormalize(venv, tmp_path / "ppo_vecnormalize_100_steps.pkl")
    assert pkl.exists() and js == tmp_path / "ppo_vecnormalize_100_steps.json"
    stats = read_json(js)
    obs = np.random.default_rng(2).normal(scale=3, size=(4, 3)).astype(np.float32)
    assert np.array_equal(stats.normalize_obs(obs), venv.normalize_obs(obs))
    assert np.array_equal(stats.normalize_reward(np.array([3.0, -40.0])), venv.normalize_reward(np.array([3.0, -40.0])))
    assert read_stats(pkl).to_dict() == stats.to_dict()  # a .pkl path reads the .json beside it
    rebuilt = load_vecnormalize(pkl, DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")]))
    assert rebuilt.training and rebuilt.gamma == 0.97 and rebuilt.clip_obs == 5.0
    assert np.array_equal(rebuilt.normalize_obs(obs), venv.normalize_obs(obs))
    assert rebuilt.ret_rms.var == venv.ret_rms.var and rebuilt.obs_rms.count == venv.obs_rms.count
    with pytest.raises(ValueError, match="ppo_vecnormalize_100_steps.pkl: statistics of observations of shape"):
        load_vecnormalize(pkl, DummyVecEnv([lambda: gymnasium.make("CartPole-v1")]))


def test_statistics_file_errors_name_the_file(tmp_path):
    good = read_json(HARD_MODEL / "vecnormalize.json")
    cases = {
        "text.json": "{oops",
        "list.json": "[1, 2]",
        "version.json": json.dumps({**good.to_dict(), "version": 9}),
        "short.json": json.dumps({**good.to_dict(), "obs_rms": {"mean": [0.0], "var": [1.0, 2.0], "count": 1}}),
        "nokey.json": json.dumps({k: v for k, v in good.to_dict().items() if k != "clip_obs"}),
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ValueError, match=f"{name}: "):
            read_stats(tmp_path / name)
    (tmp_path / "bad.pkl").write_bytes(b"\x80\x04garbage")
    with pytest.raises(UntrustedFileError, match="bad.pkl: a VecNormalize pickle holds pickled data"):
        read_stats(tmp_path / "bad.pkl")  # not even opened
    with pytest.warns(UserWarning, match="runs code"), pytest.raises(ValueError, match="bad.pkl: not a readable"):
        read_stats(tmp_path / "bad.pkl", trust=True)
    with pytest.raises(FileNotFoundError, match="nothing.json"):
        read_stats(tmp_path / "nothing.json")
    with pytest.raises(ValueError, match="x.pkl: not the VecNormalize"):
        (tmp_path / "x.pkl").write_bytes(__import__("pickle").dumps({"a": 1}))
        read_pickle(tmp_path / "x.pkl", warn=False)
    assert NormalizationStats.from_dict(good.to_dict()).to_dict() == good.to_dict()


def _model_folder(tmp_path, keep=("model.json", "model.safetensors", "config.json", "vecnormalize.json")):
    folder = tmp_path / "model"
    folder.mkdir()
    for name in keep:
        shutil.copy(HARD_MODEL / name, folder / name)
    return folder


def _sb3_files(folder: Path, size: int):
    """A trusted SB3 model.zip + vecnormalize.pkl in ``folder`` (the formats train.py also writes)."""
    import gymnasium
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    class Box(gymnasium.Env):
        observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        action_space = gymnasium.spaces.Box(-1, 1, (2,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(size, np.float32), {}

        def step(self, action):
            return np.ones(size, np.float32), 0.0, False, False, {}

    venv = VecNormalize(DummyVecEnv([Box]), norm_reward=False)
    venv.reset()
    venv.step(np.zeros((1, 2), np.float32))
    PPO("MlpPolicy", venv, n_steps=8, batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0).save(folder / "model.zip")
    venv.save(str(folder / "vecnormalize.pkl"))
    return venv


def test_loader_reads_safe_files_and_refuses_pickles_unless_trusted(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.learned import ResidualModelPolicy
    from ewf_env.core.formation_env import EWFFormationEnv
    from ewf_env.training.policy_file import convert

    env = EWFFormationEnv("hard_example")
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs[a] for a in env.agents])
    folder = _model_folder(tmp_path)
    (folder / "vecnormalize.pkl").write_bytes(b"not a pickle")  # never read while the JSON is there
    (folder / "model.zip").write_bytes(b"not a zip")  # nor this, while model.json is
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = ResidualModelPolicy(env, folder)
    assert np.array_equal(policy.normalise(batch), read_json(HARD_MODEL / "vecnormalize.json").normalize_obs(batch))
    old = tmp_path / "old"  # a run of ewf-env <= 0.4: SB3's files only
    old.mkdir()
    _sb3_files(old, env.layout.size)
    for name in ("model.zip", "vecnormalize.pkl"):
        with pytest.raises(UntrustedFileError, match=f"{name}: .* holds pickled data.*python -m ewf_env.training"):
            ResidualModelPolicy(env, old)
        if name == "model.zip":
            convert(old / "model.zip")
    with pytest.warns(UserWarning, match="vecnormalize.pkl: reading a pickle"):
        trusted = ResidualModelPolicy(env, old, trust=True)
    (old / "model.json").unlink()  # now the zip is all there is
    with pytest.warns(UserWarning, match="trusted SB3 model"), pytest.warns(UserWarning, match="reading a pickle"):
        zipped = ResidualModelPolicy(env, old / "model.zip", trust=True)
    assert np.array_equal(trusted.act_batch(batch), zipped.act_batch(batch))  # the safe copy acts as the zip
    env.close()


def test_loader_errors_name_the_file(tmp_path):
    pytest.importorskip("safetensors")
    from baselines.learned import ResidualModelPolicy, model_observation
    from ewf_env.core.formation_env import EWFFormationEnv

    env = EWFFormationEnv("hard_example")
    folder = _model_folder(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing"):
        ResidualModelPolicy(env, tmp_path / "missing.zip")
    with pytest.raises(FileNotFoundError, match="none.json"):
        ResidualModelPolicy(env, folder, vecnormalize=tmp_path / "none.json")
    (folder / "vecnormalize.json").write_text("{truncated")
    with pytest.raises(ValueError, match="vecnormalize.json: not a JSON file"):
        ResidualModelPolicy(env, folder)
    short = json.loads((HARD_MODEL / "vecnormalize.json").read_text())
    short["obs_rms"].update(mean=[0.0] * 3, var=[1.0] * 3)
    (folder / "vecnormalize.json").write_text(json.dumps(short))
    with pytest.raises(ValueError, match=r"vecnormalize.json: statistics of observations of shape \(3,\)"):
        ResidualModelPolicy(env, folder)
    shutil.copy(HARD_MODEL / "vecnormalize.json", folder / "vecnormalize.json")
    weights = (HARD_MODEL / "model.safetensors").read_bytes()
    spec = json.loads((HARD_MODEL / "model.json").read_text())
    for name, data, words in (
        ("model.safetensors", weights[:5000], "model.safetensors: not a readable safetensors file"),
        ("model.safetensors", b"\xff" * 8 + weights[8:], "model.safetensors: not a readable safetensors file"),
        ("model.json", "{", "model.json: not valid JSON"),
        ("model.json", json.dumps({**spec, "version": 7}), "model.json: not a ewf_env.policy file of version 1"),
        ("model.json", json.dumps({**spec, "activation": "gelu"}), "activation one of"),
        ("model.json", json.dumps({**spec, "actor": spec["actor"][1:]}), "does not name the actor layers"),
        ("model.json", json.dumps({**spec, "observation_size": 3}), "does not take 3 inputs"),
        ("model.json", '{"format": 1, "format": 2}', "model.json: .*format.*twice"),
    ):
        (folder / name).write_bytes(data if isinstance(data, bytes) else data.encode())
        with pytest.raises(ValueError, match=words):
            ResidualModelPolicy(env, folder)
        shutil.copy(HARD_MODEL / name, folder / name)
    from safetensors.numpy import load_file, save_file

    tensors = load_file(HARD_MODEL / "model.safetensors")
    tensors["policy/action_net.weight"][0, 0] = np.nan
    save_file(tensors, folder / "model.safetensors")
    with pytest.raises(ValueError, match="layer policy/action_net is not finite"):
        ResidualModelPolicy(env, folder)
    (folder / "config.json").write_text("{")
    for call in (lambda: ResidualModelPolicy(env, folder), lambda: model_observation(folder)):
        with pytest.raises(ValueError, match="config.json: not a JSON file"):
            call()
    env.close()


def test_resume_files_take_the_latest_and_refuse_untrusted_zips(tmp_path):
    from ewf_env.training.algo import resume_files, saved_timesteps

    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    (ckpt / "ppo_100_steps.zip").write_bytes(b"zip")
    with pytest.raises(UntrustedFileError, match="ppo_100_steps.zip: an SB3 model .zip"):
        resume_files(ckpt / "ppo_100_steps.zip")
    with pytest.raises(FileNotFoundError, match=r"no model in .*--trust-model"):
        resume_files(tmp_path)
    spec = json.loads((HARD_MODEL / "model.json").read_text())
    for steps in (100, 300, 200):
        (ckpt / f"ppo_{steps}_steps.json").write_text(json.dumps({**spec, "num_timesteps": steps}))
        (ckpt / f"ppo_{steps}_steps.safetensors").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match=r"_300_steps.json \(or ppo_vecnormalize_300_steps.pkl\)"):
        resume_files(tmp_path)
    (ckpt / "ppo_vecnormalize_300_steps.json").write_text("{}")
    files = resume_files(tmp_path)  # a run folder killed between checkpoints: its latest one
    assert files == (ckpt / "ppo_300_steps", ckpt / "ppo_vecnormalize_300_steps.json", None, 300)
    folder = _model_folder(tmp_path, keep=("model.json", "model.safetensors", "vecnormalize.json"))
    assert resume_files(folder) == (folder / "model", folder / "vecnormalize.json", None, spec["num_timesteps"])
    with pytest.raises(FileNotFoundError, match="nothing/model.json"):
        resume_files(tmp_path / "nothing" / "model.zip")
    pytest.importorskip("stable_baselines3")
    (ckpt / "old_5_steps.zip").write_bytes(b"zip")
    with pytest.raises(ValueError, match="old_5_steps.zip: not a readable SB3 model"):
        saved_timesteps(ckpt / "old_5_steps", trust=True)


def test_restore_puts_back_what_sb3_load_does(tmp_path):
    """train.py --resume from the safe files: the same tensors and optimizer state as PPO.load."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO

    from ewf_env.training import policy_file

    venv = _sb3_files(tmp_path, 5)
    trained = PPO.load(tmp_path / "model.zip", env=venv, device="cpu")
    trained.learn(16)  # optimizer moments that are not zero
    policy_file.save_model(trained, tmp_path / "model.zip")
    loaded = PPO.load(tmp_path / "model.zip", device="cpu")
    fresh = PPO("MlpPolicy", trained.env, n_steps=8, batch_size=8, policy_kwargs=dict(net_arch=[8]))
    policy_file.restore(fresh, policy_file.PolicyFile(tmp_path / "model"))
    a, b = loaded.policy.state_dict(), fresh.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    oa, ob = loaded.policy.optimizer.state_dict(), fresh.policy.optimizer.state_dict()
    assert oa["param_groups"] == ob["param_groups"]
    assert all(torch.equal(oa["state"][i][k], ob["state"][i][k]) for i in oa["state"] for k in oa["state"][i])
    assert fresh.num_timesteps == loaded.num_timesteps == 16


# -- missing optional dependencies ----------------------------------------------------------------------
HINT = ("pip install torch==2.13.0", "pip install 'stable-baselines3>=2.9'", "'safetensors>=0.4'")


@pytest.fixture
def fresh_modules(monkeypatch):
    """Undo every import made in the test (after monkeypatch's own undo)."""
    before = set(sys.modules)
    yield monkeypatch
    for name in set(sys.modules) - before:
        del sys.modules[name]


def _without(monkeypatch, top: str) -> None:
    """Make ``import top`` fail as if it were not installed; stable_baselines3 (which imports
    torch) and the training modules are imported afresh."""
    for name in [
        m
        for m in sys.modules
        if m.split(".")[0] in (top, "stable_baselines3")
        or m in ("ewf_env.training.vec_env", "ewf_env.training.subproc", "ewf_env.training.callbacks")
    ]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, top, None)


def _assert_hint(exc: BaseException, *words: str) -> None:
    text = str(exc)
    assert isinstance(exc, ModuleNotFoundError) and all(w in text for w in (*HINT, *words)), text


@pytest.mark.parametrize("missing", ["stable_baselines3", "torch"])
def test_missing_training_libraries_name_the_extra(fresh_modules, tmp_path, missing):
    from baselines.learned import ResidualModelPolicy
    from ewf_env.core.formation_env import EWFFormationEnv

    env = EWFFormationEnv("hard_example")
    _without(fresh_modules, missing)
    with pytest.raises(ModuleNotFoundError) as exc:
        require_train("the thing")
    _assert_hint(exc.value, "the thing needs", missing)
    for module in ("ewf_env.training.vec_env", "ewf_env.training.subproc", "ewf_env.training.callbacks"):
        with pytest.raises(ModuleNotFoundError) as exc:
            importlib.import_module(module)
        _assert_hint(exc.value, module)
    train = _train_module()  # importing train.py and --help need neither
    with pytest.raises(SystemExit) as done:
        train.main(["--help"])
    assert done.value.code == 0
    with pytest.raises(ModuleNotFoundError) as exc:
        train.main(["--out", str(tmp_path / "run"), "--timesteps", "10"])
    _assert_hint(exc.value, "train.py needs", missing)
    if missing == "torch":
        with pytest.raises(ModuleNotFoundError) as exc:
            ResidualModelPolicy(env, HARD_MODEL)
        _assert_hint(exc.value, "a model in the safe format needs", missing)
    else:  # the safe format flies without Stable-Baselines3
        obs, _ = env.reset(seed=0)
        assert set(ResidualModelPolicy(env, HARD_MODEL).act(obs)) == set(env.agents)
    env.close()


def test_other_missing_modules_propagate_unchanged(monkeypatch):
    other = ModuleNotFoundError("No module named 'cloudpickle'", name="cloudpickle")
    assert missing_train_extra(other, "x") is other
    monkeypatch.setitem(sys.modules, "some_absent_module_xyz", None)
    with pytest.raises(ModuleNotFoundError) as exc:
        with train_extra("x"):
            import some_absent_module_xyz  # noqa: F401
    assert "stable-baselines3" not in str(exc.value)


def test_bad_statistics_and_model_configs_are_refused_naming_the_file(tmp_path):
    from baselines.learned import _train_config

    folder = ROOT / "assets" / "models" / "recommended"
    stats = json.loads((folder / "vecnormalize.json").read_text())
    for change, words in (
        (lambda d: d.update(clip_obs=-1.0), "clip_obs must be finite and > 0"),
        (lambda d: d["obs_rms"]["var"].__setitem__(0, float("nan")), "obs_rms var must be finite and >= 0"),
        (lambda d: d["obs_rms"]["var"].__setitem__(0, -2.0), "obs_rms var must be finite and >= 0"),
        (lambda d: d["ret_rms"].update(var=float("inf")), "ret_rms var"),
        (lambda d: d.update(epsilon=0.0), "epsilon"),
    ):
        bad = json.loads(json.dumps(stats))
        change(bad)
        path = tmp_path / "vecnormalize.json"
        path.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=rf"vecnormalize.json: invalid VecNormalize statistics: {words}"):
            read_stats(path)
    config = json.loads((folder / "config.json").read_text())
    for key, value, words in (
        ("action_repeat", 2.7, "is not an int"),
        ("action_repeat", 10**9, r"--action-repeat must be in \[1, 1,000\]"),
        ("residual_scale", float("inf"), r"--residual-scale must be in \[0, 4\]"),
    ):
        run = tmp_path / f"{key}_{value}"
        run.mkdir()
        (run / "config.json").write_text(json.dumps({**config, key: value}))
        with pytest.raises(ValueError, match=rf"config.json: .*{words}"):
            _train_config(run)
    assert _train_config(folder)["action_repeat"] == config["action_repeat"]


def test_run_files_are_written_whole_or_not_at_all(tmp_path):
    import errno

    from ewf_env.training.files import write_text
    from ewf_env.training.policy_file import save_model

    class DiskFull:  # an SB3 model whose save writes half the file, then the disk is full
        def save(self, path):
            Path(path).write_bytes(b"PK\x03\x04 half a zip")
            raise OSError(errno.ENOSPC, "No space left on device")

    target = tmp_path / "model.zip"
    with pytest.raises(OSError, match="No space left"):
        save_model(DiskFull(), target)
    assert list(tmp_path.iterdir()) == []  # no truncated model.zip, no temporary left behind
    write_text(tmp_path / "summary.json", '{"ok": 1}\n')
    with pytest.raises(RuntimeError, match="killed mid-write"):
        from ewf_env.training.files import atomic_path

        with atomic_path(tmp_path / "summary.json") as tmp:
            tmp.write_text('{"ok": ')
            raise RuntimeError("killed mid-write")
    assert (tmp_path / "summary.json").read_text() == '{"ok": 1}\n'  # the old file, whole
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]
