"""What a harness policy spec names, and how one is built and checked: a scripted baseline's name
(``baselines.POLICIES``), ``residual:PATH`` (a model of ``train.py``, ``baselines.learned``) or
``rllib:PATH`` (a run of ``train.py --backend rllib``, ``baselines.rllib_policy``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

from ewf_env.core.formation_env import EWFFormationEnv


def scenario_for(suite: str, seed: int) -> Any:
    if suite == "paper":
        return "paper"
    from ewf_env.suite import suite_scenario

    return suite_scenario(suite, seed)


def make_env_and_policy(
    spec: str, scenario: Any, policy: bool = True, trust: bool = False, pin: str | None = None
) -> tuple[EWFFormationEnv, Any]:
    """``spec`` is a policy name (see ``baselines.POLICIES``), ``residual:PATH`` or ``rllib:PATH``;
    with ``policy=False`` the env alone (its scenario, as the policy needs it) and None. ``trust``
    lets a model's pickles be read (see the module docstring); a residual's files must still have
    the digest ``pin`` (``baselines.learned.model_digest``) if one is given."""
    from baselines import make_policy

    name, _, arg = spec.partition(":")
    if name == "residual":  # the env gets the observation fields the model was trained with
        from baselines.learned import ResidualModelPolicy, model_env

        env = model_env(scenario, arg)
        return env, ResidualModelPolicy(env, arg, trust=trust, pin=pin) if policy else None
    if name == "rllib":  # a run of train.py --backend rllib (baselines.rllib_policy)
        from baselines.rllib_policy import RLlibModelPolicy, rllib_env

        env = rllib_env(scenario, arg)
        return env, RLlibModelPolicy(env, arg, trust=trust) if policy else None
    env = EWFFormationEnv(scenario, action_mode="absolute")
    return env, make_policy(name, env) if policy else None


def one_torch_thread(load: bool = False) -> None:
    """A learned policy flies on one torch intra-op thread wherever its episode runs: a matmul
    sums in another order on more threads, and a last-bit difference in an action grows into
    another flight, so local workers and Ray tasks must agree. Called after the policy is built,
    because building it is what imports torch. (It is also faster: two threads on two busy cores
    made a 153x128 layer take milliseconds.)

    With ``load``, torch is imported first: the main process calls it so before it builds a
    model, because a worker forked from a process whose OpenMP pool has run hangs at its first
    parallel operation (GNU libgomp is not fork-safe; a 256x256 layer's copy is large enough to
    run in parallel, and every worker of the harness hung on one)."""
    if load and "torch" not in sys.modules and importlib.util.find_spec("torch") is not None:
        import torch  # noqa: F401
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def check_policy(spec: str, suite: str, trust: bool) -> None:
    """``ValueError`` naming ``--policies`` unless ``spec`` can fly: a known name, a model that loads
    (so a missing, corrupt or untrusted one fails before anything flies), an RLlib run with ray
    installed and ``trust``."""
    from baselines import POLICIES
    from ewf_env.suite import SUITE_NAMES

    name, _, arg = spec.partition(":")
    if name == "residual":
        if not arg:
            raise ValueError("--policies: residual needs a model path, residual:PATH")
        from baselines.learned import _model_file
        from ewf_env.training.optional import INSTALL_HINT

        try:
            _model_file(Path(arg))
        except FileNotFoundError as exc:
            raise ValueError(f"--policies: {exc}") from None
        missing = [m for m in ("torch", "safetensors") if importlib.util.find_spec(m) is None]
        if missing:
            raise ValueError(f"--policies residual:... needs {', '.join(missing)}: {INSTALL_HINT}")
        if suite == "paper" or suite in SUITE_NAMES:
            one_torch_thread(load=True)  # before any torch op in this process, which the workers fork
            try:  # a corrupt model fails now, not after the policies before it have flown
                env, _ = make_env_and_policy(spec, scenario_for(suite, 0 if suite == "paper" else 90_000), trust=trust)
                env.close()
            except (OSError, ValueError) as exc:
                raise ValueError(f"--policies {spec}: {exc}") from None
    elif name == "rllib":
        from ewf_env.training.rllib import run_files

        try:
            run_files(arg or ".")
        except FileNotFoundError as exc:
            raise ValueError(f"--policies: {exc}") from None
        if importlib.util.find_spec("ray") is None:
            from ewf_env.training.rllib import RLLIB_HINT

            raise ValueError(f"--policies rllib:... needs ray[rllib]: {RLLIB_HINT}")
        if not trust:
            raise ValueError(
                f"--policies {spec}: an RLlib checkpoint holds pickled data, and reading it runs whatever code "
                "the file names: pass --trust-model for a run you trust"
            )
    elif name not in POLICIES:
        raise ValueError(f"--policies: unknown policy {spec!r}; use {', '.join(POLICIES)}, residual:PATH or rllib:PATH")
