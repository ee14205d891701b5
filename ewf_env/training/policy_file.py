"""The safe model format: a trained policy that can be read without running code.

An SB3 model ``.zip`` pickles parts of itself (its spaces, schedules, ...) and unpickling runs
whatever the file names, so ``train.py`` writes, beside every ``X.zip`` it saves, the same model
as two files that are only data:

    X.safetensors   every tensor of the model: the policy's (actor, critic, log_std) under
                    ``policy/<key>``, each optimizer's state under ``<name>/state/<i>/<key>``,
                    SAC's entropy coefficient under ``log_ent_coef``
    X.json          {"format": "ewf_env.policy", "version": 1, "algo": "ppo" | "sac",
                     "activation": "tanh" | "relu", "actor": [linear layer keys, input first],
                     "output": "mean" | "tanh", "observation_size": 97, "action_size": 2,
                     "num_timesteps": ..., "observation": {config.json's observation fields},
                     "optimizers": {name: {"param_groups": [...], "state": {i: {scalars}}}}}

safetensors is a JSON header and raw little-endian arrays (no code, sizes checked before any
read). ``Actor`` flies the weights with the torch operations SB3's ``predict(deterministic=True)``
uses, so its actions are SB3's bit for bit, without Stable-Baselines3. ``restore`` puts every
tensor back into a fresh SB3 model for ``train.py --resume``.

Converting a trusted ``.zip`` (reading it unpickles it, so trusted files only):
``python -m ewf_env.training.policy_file MODEL.zip ...``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .files import atomic_path, convert_main, read_json, write_text
from .optional import train_extra

FORMAT, VERSION = "ewf_env.policy", 1
MAX_BYTES = 256 * 2**20  # a 64x64 residual is 100 kB; a file beyond this is not one of ours
ACTORS = {  # the deterministic action's path through SB3's policy state_dict, and its output
    "ppo": ("policy/mlp_extractor.policy_net.", "policy/action_net", "mean"),
    "sac": ("policy/actor.latent_pi.", "policy/actor.mu", "tanh"),
}
ACTIVATIONS = ("tanh", "relu")


def stem(path: str | Path) -> Path:
    """``X`` for ``X``, ``X.zip``, ``X.json`` or ``X.safetensors``."""
    path = Path(path)
    return path.with_suffix("") if path.suffix in (".zip", ".json", ".safetensors") else path


def exists(path: str | Path) -> bool:
    s = stem(path)
    return s.with_suffix(".json").is_file() and s.with_suffix(".safetensors").is_file()


def _actor_keys(algo: str, state: dict[str, Any]) -> list[str]:
    hidden_prefix, head, _ = ACTORS[algo]
    hidden = sorted(
        {k[: -len(".weight")] for k in state if k.startswith(hidden_prefix) and k.endswith(".weight")},
        key=lambda k: int(k[len(hidden_prefix) :]),
    )
    return [*hidden, head]


def _activation(model) -> str:
    fn = getattr(model.policy, "activation_fn", None)
    name = getattr(fn, "__name__", "").lower()
    if name not in ACTIVATIONS:
        raise ValueError(f"the safe format knows the activations {ACTIVATIONS}, this model has {fn!r}")
    return name


def save_policy(model, path: str | Path, observation: dict | None = None) -> tuple[Path, Path]:
    """``X.json`` and ``X.safetensors`` for the SB3 model ``model`` (PPO or SAC), atomically."""
    with train_extra("saving a model"):
        import torch
        from safetensors.torch import save_file

    algo = type(model).__name__.lower()
    if algo not in ACTORS:
        raise ValueError(f"the safe format holds PPO and SAC models, not {type(model).__name__}")
    tensors: dict[str, torch.Tensor] = {}
    optimizers: dict[str, Any] = {}
    names, variables = model._get_torch_save_params()
    for name in names:
        obj = model
        for part in name.split("."):
            obj = getattr(obj, part)
        sd = obj.state_dict()
        if isinstance(obj, torch.optim.Optimizer):
            scalars: dict[str, dict[str, Any]] = {}
            for i, entry in sd["state"].items():
                for key, value in entry.items():
                    if torch.is_tensor(value):
                        tensors[f"{name}/state/{i}/{key}"] = value
                    else:
                        scalars.setdefault(str(i), {})[key] = value
            optimizers[name] = {"param_groups": sd["param_groups"], "state": scalars}
        else:
            tensors.update({f"{name}/{k}": v for k, v in sd.items()})
    for name in variables:
        tensors[name] = getattr(model, name)
    tensors = {k: v.detach().cpu().clone().contiguous() for k, v in tensors.items()}
    spec = {
        "format": FORMAT,
        "version": VERSION,
        "algo": algo,
        "activation": _activation(model),
        "actor": _actor_keys(algo, tensors),
        "output": ACTORS[algo][2],
        "observation_size": int(np.prod(model.observation_space.shape)),
        "action_size": int(np.prod(model.action_space.shape)),
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "observation": observation or {},
        "optimizers": optimizers,
    }
    s = stem(path)
    with atomic_path(s.with_suffix(".safetensors")) as tmp:
        save_file(tensors, str(tmp), metadata={"format": FORMAT})
    return write_text(s.with_suffix(".json"), json.dumps(spec, indent=1) + "\n"), s.with_suffix(".safetensors")


def save_model(model, path: str | Path, observation: dict | None = None) -> Path:
    """``model.save(X.zip)`` (for SB3's ``load``) and ``save_policy`` (``X.json`` +
    ``X.safetensors``, what the loaders read), every file atomically; ``X.zip`` returned."""
    path = Path(path)
    with atomic_path(path) as tmp:
        model.save(tmp)
    save_policy(model, path, observation)
    return path


class PolicyFile:
    """A checked ``X.json`` + ``X.safetensors``: ``spec`` (the JSON) and ``tensors`` (torch).

    Every check names the file: the format and version, the algorithm, the actor's layers and
    their shapes (a chain from ``observation_size`` to ``action_size``), finite weights.
    """

    def __init__(self, path: str | Path) -> None:
        with train_extra("a model in the safe format"):
            import torch
            from safetensors import SafetensorError
            from safetensors.torch import load_file

        s = stem(path)
        self.json_path, self.weights_path = s.with_suffix(".json"), s.with_suffix(".safetensors")
        for p in (self.json_path, self.weights_path):
            if not p.is_file():
                raise FileNotFoundError(f"no model file {p}")
            if p.stat().st_size > MAX_BYTES:
                raise ValueError(f"{p}: {p.stat().st_size} bytes, more than a policy's {MAX_BYTES}")
        spec = read_json(self.json_path)
        if not isinstance(spec, dict) or spec.get("format") != FORMAT or spec.get("version") != VERSION:
            raise ValueError(f"{self.json_path}: not a {FORMAT} file of version {VERSION}")
        if spec.get("algo") not in ACTORS or spec.get("activation") not in ACTIVATIONS:
            raise ValueError(
                f"{self.json_path}: algo must be one of {list(ACTORS)} and activation one of {list(ACTIVATIONS)}"
            )
        try:
            tensors = load_file(str(self.weights_path))
        except (SafetensorError, OSError, ValueError) as exc:
            raise ValueError(f"{self.weights_path}: not a readable safetensors file ({exc})") from None
        # copies: safetensors' tensors may sit at any byte offset, and torch's one-row matrix
        # product sums in another order on memory that is not 64-byte aligned (a last-bit change)
        self.spec, self.tensors = spec, {k: v.clone() for k, v in tensors.items()}
        self.layers = self._layers(torch)

    def _layers(self, torch) -> list[tuple[Any, Any]]:
        actor = self.spec.get("actor")
        if not isinstance(actor, list) or not actor or actor != _actor_keys(self.spec["algo"], self.tensors):
            raise ValueError(f"{self.json_path}: 'actor' does not name the actor layers of {self.weights_path.name}")
        width = self.spec.get("observation_size")
        layers = []
        for key in actor:
            w, b = self.tensors.get(f"{key}.weight"), self.tensors.get(f"{key}.bias")
            if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != width:
                raise ValueError(f"{self.weights_path}: layer {key} does not take {width} inputs")
            if w.dtype != torch.float32 or not (torch.isfinite(w).all() and torch.isfinite(b).all()):
                raise ValueError(f"{self.weights_path}: layer {key} is not finite float32")
            layers.append((w, b))
            width = w.shape[0]
        if width != self.spec.get("action_size"):
            raise ValueError(
                f"{self.weights_path}: the actor gives {width} actions, not {self.json_path.name}'s action_size"
            )
        return layers


class Actor:
    """The deterministic action of a ``PolicyFile``: what SB3's ``predict(obs, deterministic=True)``
    returns, bit for bit (the same torch operations on float32; PPO's mean clipped to [-1, 1],
    SAC's tanh mean mapped through SB3's ``unscale_action`` for [-1, 1])."""

    def __init__(self, pf: PolicyFile) -> None:
        import torch

        self._torch, self.layers = torch, pf.layers
        self.output = pf.spec["output"]
        self.activation = torch.tanh if pf.spec["activation"] == "tanh" else torch.relu
        self.observation_size = int(pf.spec["observation_size"])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        torch, linear = self._torch, self._torch.nn.functional.linear
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.observation_size)
            for i, (w, b) in enumerate(self.layers):
                x = linear(x, w, b)
                if i < len(self.layers) - 1:
                    x = self.activation(x)
            if self.output == "tanh":
                x = torch.tanh(x)
            a = x.numpy()
        low, high = np.float32(-1.0), np.float32(1.0)
        if self.output == "tanh":
            return low + (0.5 * (a + 1.0) * (high - low))
        return np.clip(a, low, high)


def restore(model, pf: PolicyFile) -> None:
    """Every tensor of ``pf`` back into ``model`` (a fresh SB3 model of the same configuration):
    the policy, the optimizers' states, SAC's entropy coefficient, ``num_timesteps``."""
    import torch

    names, variables = model._get_torch_save_params()
    for name in names:
        obj = model
        for part in name.split("."):
            obj = getattr(obj, part)
        prefix = f"{name}/"
        if isinstance(obj, torch.optim.Optimizer):
            saved = pf.spec.get("optimizers", {}).get(name)
            if saved is None:
                raise ValueError(f"{pf.json_path}: no state of the optimizer {name}")
            state: dict[int, dict[str, Any]] = {}
            for key, value in pf.tensors.items():
                if key.startswith(prefix + "state/"):
                    i, k = key[len(prefix + "state/") :].split("/", 1)
                    state.setdefault(int(i), {})[k] = value
            for i, scalars in saved["state"].items():
                state.setdefault(int(i), {}).update(scalars)
            groups = [{**g, "betas": tuple(g["betas"])} if "betas" in g else g for g in saved["param_groups"]]
            obj.load_state_dict({"state": state, "param_groups": groups})
        else:
            sd = {k[len(prefix) :]: v for k, v in pf.tensors.items() if k.startswith(prefix)}
            try:
                obj.load_state_dict(sd)
            except RuntimeError as exc:
                raise ValueError(f"{pf.weights_path}: does not fit this model's {name} ({exc})") from None
    with torch.no_grad():
        for name in variables:
            getattr(model, name).copy_(pf.tensors[name])
    model.num_timesteps = int(pf.spec["num_timesteps"])
    model._n_updates = int(pf.spec.get("n_updates", 0))


def convert(zip_path: str | Path) -> Path:
    """``X.json`` + ``X.safetensors`` beside the trusted SB3 ``X.zip`` (PPO or SAC); checks that
    the new files act as the zip does."""
    with train_extra("converting a model"):
        from stable_baselines3 import PPO, SAC
        from stable_baselines3.common.save_util import load_from_zip_file

    zip_path = Path(zip_path)
    if not zip_path.is_file():
        raise FileNotFoundError(f"no SB3 model {zip_path}")
    data, _, _ = load_from_zip_file(str(zip_path), load_data=True, device="cpu")
    algo = SAC if "ent_coef" in data and "buffer_size" in data else PPO
    model = algo.load(str(zip_path), device="cpu")
    config = zip_path.parent / "config.json"
    observation = json.loads(config.read_text()).get("observation", {}) if config.is_file() else {}
    json_path, _ = save_policy(model, zip_path, observation)
    actor, rng = Actor(PolicyFile(json_path)), np.random.default_rng(0)
    for rows in (1, 7, 256):  # one row takes another matrix-product kernel than many
        obs = rng.normal(size=(rows, *model.observation_space.shape)).astype(np.float32)
        if not np.array_equal(actor(obs), model.predict(obs, deterministic=True)[0]):
            raise ValueError(f"{json_path}: does not act as {zip_path} does")
    return json_path


if __name__ == "__main__":
    raise SystemExit(
        convert_main(
            convert,
            "usage: python -m ewf_env.training.policy_file MODEL.zip ...  (writes MODEL.json and "
            "MODEL.safetensors beside each; reading a zip unpickles it, so trusted files only)",
        )
    )
