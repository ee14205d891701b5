"""``SubprocAgentVecEnv``: several ``AgentVecEnv`` in worker processes behind one VecEnv contract."""

from __future__ import annotations

import multiprocessing as mp
import signal
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .optional import train_extra

with train_extra("ewf_env.training.subproc (SubprocAgentVecEnv)"):
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices, VecEnvStepReturn


def _handle(venv: VecEnv, cmd: str, data: Any) -> Any:
    """One command of the SubprocAgentVecEnv protocol, run on the VecEnv that serves it."""
    if cmd == "step":
        venv.step_async(data)
        obs, rews, dones, infos = venv.step_wait()
        return obs, rews, dones, infos, {int(i): venv.reset_infos[i] for i in np.flatnonzero(dones)}
    if cmd == "reset":
        venv._seeds, venv._options = data
        return venv.reset(), venv.reset_infos
    if cmd == "get_attr":
        return venv.get_attr(*data)
    if cmd == "set_attr":
        return venv.set_attr(*data)
    if cmd == "env_method":
        name, args, kwargs, idx = data
        return venv.env_method(name, *args, indices=idx, **kwargs)
    if cmd == "env_is_wrapped":
        return venv.env_is_wrapped(*data)
    if cmd == "get_images":
        return venv.get_images()
    if cmd == "close":
        return venv.close()
    raise ValueError(f"unknown command {cmd!r}")


def _worker(remote, parent_remote, venv_fn_wrapper) -> None:
    # Ctrl-C reaches the whole process group: the parent stops learning and saves, which needs
    # its workers alive; they end when the parent closes them, or at EOF when it dies
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_remote.close()
    try:
        venv = venv_fn_wrapper.var()
        remote.send((True, (venv.num_envs, venv.observation_space, venv.action_space)))
    except BaseException:
        remote.send((False, traceback.format_exc()))
        return
    while True:
        try:
            cmd, data = remote.recv()
        except EOFError:
            break
        try:
            remote.send((True, _handle(venv, cmd, data)))
        except BaseException:
            remote.send((False, traceback.format_exc()))
        if cmd == "close":
            break
    remote.close()


class _InProcess:
    """The ``send``/``recv`` end of a VecEnv that lives in this process: ``send`` runs the command
    (so, sent last, it overlaps with the workers' steps) and ``recv`` returns its reply."""

    def __init__(self, venv_fn: Callable[[], VecEnv]) -> None:
        self.venv = venv_fn()
        self._reply: Any = (True, (self.venv.num_envs, self.venv.observation_space, self.venv.action_space))

    def send(self, message: tuple[str, Any]) -> None:
        cmd, data = message
        try:
            self._reply = (True, _handle(self.venv, cmd, data))
        except BaseException:
            self._reply = (False, traceback.format_exc())

    def recv(self) -> Any:
        reply, self._reply = self._reply, None
        return reply

    def close(self) -> None:
        pass


class SubprocAgentVecEnv(VecEnv):
    """Several VecEnvs (typically ``AgentVecEnv``s), each in its own process, as one VecEnv.

    ``venv_fns`` are zero-argument callables that build a VecEnv; they are cloudpickled to the
    workers and called there (the envs themselves are never pickled). Slots are the workers'
    slots in order; ``seed``/``reset`` hand each worker its slots' seeds, so with
    ``AgentVecEnv`` workers the env seeds are the same as in one process. Errors in a worker are
    raised here as ``RuntimeError`` with the worker's traceback. ``start_method`` defaults to
    ``forkserver`` where available (as SB3's SubprocVecEnv), else ``spawn``.

    ``in_main=True`` runs the *last* VecEnv in this process instead of a worker: its step runs
    while the workers step theirs, so N VecEnvs use N processes, not N + 1, and the main process
    does useful work instead of waiting for a pipe. Measured on the 2-core VM (hard tier, N = 10,
    zero actions, env stepping only): one process 15.4k agent-steps/s with 8 envs; two processes
    with 4 envs each 20.0k (two workers) and 20.7k (``in_main``); with 2 envs each no gain at all
    (11.8k vs 12.9k for 4 envs in one process): a pipe round trip costs ~0.3-0.6 ms here (vCPU
    wake-ups), so each process needs several envs per step to pay for it. PPO's own update runs in
    the main process and is about half of the training time, so ``train.py`` gains less.
    """

    def __init__(
        self, venv_fns: Sequence[Callable[[], VecEnv]], start_method: str | None = None, in_main: bool = False
    ) -> None:
        if not venv_fns:
            raise ValueError("SubprocAgentVecEnv needs at least one VecEnv factory")
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes: list[Any] = []
        self.processes = []
        self.closed = False
        remote_fns = list(venv_fns[:-1]) if in_main else list(venv_fns)
        for fn in remote_fns:
            remote, work_remote = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(fn)), daemon=True)
            p.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(p)
        if in_main:
            self.remotes.append(_InProcess(venv_fns[-1]))
        infos = [self._recv(r) for r in self.remotes]
        counts = [n for n, _, _ in infos]
        obs_space, act_space = infos[0][1], infos[0][2]
        for _, o, a in infos:
            if o != obs_space or a != act_space:
                self.close()
                raise ValueError(f"workers have different spaces: {o} / {a} vs {obs_space} / {act_space}")
        self.offsets = np.cumsum([0] + counts).tolist()
        self._waiting = False
        super().__init__(self.offsets[-1], obs_space, act_space)

    def _recv(self, remote) -> Any:
        ok, payload = remote.recv()
        if not ok:
            raise RuntimeError(f"a SubprocAgentVecEnv worker failed:\n{payload}")
        return payload

    def _split(self, indices: VecEnvIndices) -> list[tuple[int, list[int], list[int]]]:
        """(worker, local slot indices, positions in the index list) per targeted worker."""
        groups: dict[int, tuple[list[int], list[int]]] = {}
        for pos, slot in enumerate(self._get_indices(indices)):
            w = int(np.searchsorted(self.offsets, slot, side="right") - 1)
            loc, poss = groups.setdefault(w, ([], []))
            loc.append(slot - self.offsets[w])
            poss.append(pos)
        return [(w, loc, poss) for w, (loc, poss) in groups.items()]

    def _call(self, cmd: str, indices: VecEnvIndices, make_data: Callable[[list[int]], Any]) -> list[Any]:
        groups = self._split(indices)
        for w, loc, _ in groups:
            self.remotes[w].send((cmd, make_data(loc)))
        out: list[Any] = [None] * sum(len(p) for _, _, p in groups)
        for w, _, poss in groups:
            result = self._recv(self.remotes[w])
            if result is not None:
                for pos, value in zip(poss, result):
                    out[pos] = value
        return out

    def reset(self):
        for w, remote in enumerate(self.remotes):
            lo, hi = self.offsets[w], self.offsets[w + 1]
            remote.send(("reset", (self._seeds[lo:hi], self._options[lo:hi])))
        obs = []
        for w, remote in enumerate(self.remotes):
            o, infos = self._recv(remote)
            obs.append(o)
            self.reset_infos[self.offsets[w] : self.offsets[w + 1]] = infos
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for w, remote in enumerate(self.remotes):
            remote.send(("step", actions[self.offsets[w] : self.offsets[w + 1]]))
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        results = [self._recv(r) for r in self.remotes]
        self._waiting = False
        obs, rews, dones, infos, reset_infos = zip(*results)
        for w, part in enumerate(reset_infos):  # the reset infos of the workers' auto-resets
            for i, info in part.items():
                self.reset_infos[self.offsets[w] + i] = info
        return (
            np.concatenate(obs),
            np.concatenate(rews).astype(np.float32),
            np.concatenate(dones).astype(bool),
            [i for part in infos for i in part],
        )

    def close(self) -> None:
        if self.closed:
            return
        if self._waiting:
            for r in self.remotes:
                try:
                    r.recv()
                except EOFError:
                    pass
        for r in self.remotes:
            try:
                r.send(("close", None))
                r.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for p in self.processes:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, lambda loc: (attr_name, loc))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", indices, lambda loc: (attr_name, value, loc))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call("env_method", indices, lambda loc: (method_name, method_args, method_kwargs, loc))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self._call("env_is_wrapped", indices, lambda loc: (wrapper_class, loc))

    def get_images(self) -> Sequence[np.ndarray | None]:
        for r in self.remotes:
            r.send(("get_images", None))
        return [img for r in self.remotes for img in self._recv(r)]
