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

from ewf_env.training.config import TrainConfig, parse, parse_args
from ewf_env.training.optional import missing_train_extra, require_train, train_extra
from ewf_env.training.stats import NormalizationStats, read_json, read_pickle, read_stats

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted(p.parent for p in (ROOT / "assets" / "models").glob("*/model.zip"))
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
    options = [k for k in shipped if k not in ("observation", "resolved")]
    # options newer than the shipped model (their defaults apply to it)
    added: set[str] = set()
    assert [k for k in TrainConfig().to_dict() if k not in added] == options  # same keys, same order
    cfg = TrainConfig.from_json(ROOT / "assets" / "models" / "recommended" / "config.json")
    assert cfg.observation_frame == "body" and cfg.n_uavs == [5, 6, 7, 8, 9, 10] and cfg.batch_size == 2304
    for folder in MODELS:  # older configs (fewer keys) read too
        assert TrainConfig.from_json(folder / "config.json").tier in ("hard", "open")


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
def test_shipped_json_statistics_equal_their_pickles(folder):
    safe, pickled = read_json(folder / "vecnormalize.json"), read_pickle(folder / "vecnormalize.pkl", warn=False)
    assert safe.to_dict() == pickled.to_dict()
    x = np.random.default_rng(0).normal(scale=5, size=(9, safe.obs_mean.size)).astype(np.float32)
    assert np.array_equal(safe.normalize_obs(x), pickled.normalize_obs(x))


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
    with pytest.warns(UserWarning, match="runs code"), pytest.raises(ValueError, match="bad.pkl: not a readable"):
        read_stats(tmp_path / "bad.pkl")
    with pytest.raises(FileNotFoundError, match="nothing.json"):
        read_stats(tmp_path / "nothing.json")
    with pytest.raises(ValueError, match="x.pkl: not the VecNormalize"):
        (tmp_path / "x.pkl").write_bytes(__import__("pickle").dumps({"a": 1}))
        read_pickle(tmp_path / "x.pkl", warn=False)
    assert NormalizationStats.from_dict(good.to_dict()).to_dict() == good.to_dict()


def _model_folder(tmp_path, keep=("model.zip", "config.json", "vecnormalize.json", "vecnormalize.pkl")):
    folder = tmp_path / "model"
    folder.mkdir()
    for name in keep:
        shutil.copy(HARD_MODEL / name, folder / name)
    return folder


def test_loader_prefers_json_and_warns_on_a_pickle(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.learned import ResidualModelPolicy
    from ewf_env.core.formation_env import EWFFormationEnv

    env = EWFFormationEnv("hard_example")
    folder = _model_folder(tmp_path)
    (folder / "vecnormalize.pkl").write_bytes(b"not a pickle")  # never read while the JSON is there
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy = ResidualModelPolicy(env, folder)
    obs, _ = env.reset(seed=0)
    batch = np.stack([obs[a] for a in env.agents])
    assert np.array_equal(policy.normalise(batch), read_json(HARD_MODEL / "vecnormalize.json").normalize_obs(batch))
    only_pkl = tmp_path / "only_pkl"
    shutil.copytree(HARD_MODEL, only_pkl, ignore=shutil.ignore_patterns("*.json"))
    shutil.copy(HARD_MODEL / "config.json", only_pkl / "config.json")
    with pytest.warns(UserWarning, match="vecnormalize.pkl: reading a pickle, which runs code"):
        old = ResidualModelPolicy(env, only_pkl)
    assert np.array_equal(old.act_batch(batch), policy.act_batch(batch))
    env.close()


def test_loader_errors_name_the_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    from baselines.learned import ResidualModelPolicy, model_observation
    from ewf_env.core.formation_env import EWFFormationEnv

    env = EWFFormationEnv("hard_example")
    folder = _model_folder(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing.zip"):
        ResidualModelPolicy(env, tmp_path / "missing.zip")
    with pytest.raises(FileNotFoundError, match="none.json"):
        ResidualModelPolicy(env, folder, vecnormalize=tmp_path / "none.json")
    (folder / "vecnormalize.json").write_text("{truncated")
    with pytest.raises(ValueError, match="vecnormalize.json: not a JSON file"):
        ResidualModelPolicy(env, folder)
    (folder / "vecnormalize.json").unlink()
    (folder / "vecnormalize.pkl").write_bytes(b"\x80\x04\x95garbage")
    with (
        pytest.warns(UserWarning, match="runs code"),
        pytest.raises(ValueError, match="vecnormalize.pkl: not a readable"),
    ):
        ResidualModelPolicy(env, folder)
    (folder / "vecnormalize.pkl").unlink()
    short = json.loads((HARD_MODEL / "vecnormalize.json").read_text())
    short["obs_rms"].update(mean=[0.0] * 3, var=[1.0] * 3)
    (folder / "vecnormalize.json").write_text(json.dumps(short))
    with pytest.raises(ValueError, match=r"vecnormalize.json: statistics of observations of shape \(3,\)"):
        ResidualModelPolicy(env, folder)
    (folder / "model.zip").write_bytes((HARD_MODEL / "model.zip").read_bytes()[:5000])
    with pytest.raises(ValueError, match="model.zip: not a readable SB3 PPO model"):
        ResidualModelPolicy(env, folder)
    (folder / "config.json").write_text("{")
    for call in (lambda: ResidualModelPolicy(env, folder), lambda: model_observation(folder)):
        with pytest.raises(ValueError, match="config.json: not a JSON file"):
            call()
    env.close()


def test_resume_files_prefer_json_and_name_what_is_missing(tmp_path):
    from ewf_env.training.algo import resume_files, saved_timesteps

    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    (ckpt / "ppo_100_steps.zip").write_bytes(b"zip")
    with pytest.raises(FileNotFoundError, match=r"_100_steps.json \(or ppo_vecnormalize_100_steps.pkl\)"):
        resume_files(ckpt / "ppo_100_steps.zip")
    (ckpt / "ppo_vecnormalize_100_steps.pkl").write_bytes(b"pkl")
    assert resume_files(ckpt / "ppo_100_steps.zip").stats.name == "ppo_vecnormalize_100_steps.pkl"  # an old run
    (ckpt / "ppo_vecnormalize_100_steps.json").write_text("{}")
    files = resume_files(ckpt / "ppo_100_steps.zip")
    assert files.stats.name == "ppo_vecnormalize_100_steps.json" and files.buffer is None
    folder = _model_folder(tmp_path, keep=("model.zip", "vecnormalize.json"))
    assert resume_files(folder) == (folder / "model.zip", folder / "vecnormalize.json", None)
    with pytest.raises(FileNotFoundError, match="nothing/model.zip"):
        resume_files(tmp_path / "nothing" / "model.zip")
    pytest.importorskip("stable_baselines3")
    assert saved_timesteps(folder / "model.zip") > 0
    with pytest.raises(ValueError, match="ppo_100_steps.zip: not a readable SB3 model"):
        saved_timesteps(ckpt / "ppo_100_steps.zip")


# -- missing optional dependencies ----------------------------------------------------------------------
HINT = ("pip install 'ewf-env[train]'", "pip install torch==2.13.0")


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
    with pytest.raises(ModuleNotFoundError) as exc:
        ResidualModelPolicy(env, HARD_MODEL)
    env.close()
    _assert_hint(exc.value, "residual policy", missing)


def test_other_missing_modules_propagate_unchanged(monkeypatch):
    other = ModuleNotFoundError("No module named 'cloudpickle'", name="cloudpickle")
    assert missing_train_extra(other, "x") is other
    monkeypatch.setitem(sys.modules, "some_absent_module_xyz", None)
    with pytest.raises(ModuleNotFoundError) as exc:
        with train_extra("x"):
            import some_absent_module_xyz  # noqa: F401
    assert "ewf-env[train]" not in str(exc.value)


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

    from ewf_env.training.files import save_model, write_text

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
