"""PPO on the batched core with nothing but Gymnasium and torch, CleanRL-style: one file, top to bottom.

    python examples/ppo_uav_slots.py --num-envs 64 --total-timesteps 200000

Every UAV of a stream of ``open`` fields is one sub-env of ``ewf/UAVSlots-v0`` (one policy shared
by all UAVs, as train.py trains); ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
returns the batched core. The env auto-resets Gymnasium's default way (``NEXT_STEP``): the step
after a sub-env's episode ended returns its first observation and ignores its action, so that
step is masked out of the loss; a truncation (``max_cycles``, or the slot's field ended because
another UAV left) bootstraps from the last observation. The actor starts near the zero residual
(the EWF expert) with a small action noise.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import gymnasium
import numpy as np
import torch
from torch import nn

import ewf_env  # noqa: F401  (registers ewf/UAVSlots-v0)


@dataclasses.dataclass
class Args:
    seed: int = 0
    tier: str = "open"
    num_envs: int = 64  # UAV slots (sub-envs) of the batched core
    n_uavs: int = 5  # UAVs per field
    action_repeat: int = 5  # env steps (0.02 s) per decision
    max_cycles: int = 0  # env steps per episode; 0: each field's own
    total_timesteps: int = 200_000  # decisions over all slots
    num_steps: int = 64  # decisions per slot per rollout
    learning_rate: float = 3e-4
    gamma: float = 0.98
    gae_lambda: float = 0.95
    num_minibatches: int = 4
    update_epochs: int = 5
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0


def parse_args() -> Args:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(Args):
        ap.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    return Args(**vars(ap.parse_args()))


def layer(n_in: int, n_out: int, gain: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, gain)
    nn.init.zeros_(lin.bias)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, log_std: float) -> None:
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, act_dim, 0.01))
        self.log_std = nn.Parameter(torch.full((act_dim,), log_std))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)

    def act(self, obs: torch.Tensor, action: torch.Tensor | None = None):
        dist = torch.distributions.Normal(self.actor(obs), self.log_std.exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(obs)


def main(args: Args) -> dict[str, float]:
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    envs = gymnasium.make_vec(
        "ewf/UAVSlots-v0",
        num_envs=args.num_envs,
        vectorization_mode="vector_entry_point",
        tier=args.tier,
        n_uavs=args.n_uavs,
        action_repeat=args.action_repeat,
        observation_frame="body",
        reward_profile="safety",
        residual_gate="threat",
        **({"max_cycles": args.max_cycles} if args.max_cycles else {}),
    )
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    K, obs_dim = envs.num_envs, envs.single_observation_space.shape[0]
    agent = Agent(obs_dim, envs.single_action_space.shape[0], args.log_std_init)
    optim = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    obs_buf = torch.zeros((args.num_steps, K, obs_dim))
    act_buf = torch.zeros((args.num_steps, K, 2))
    logp_buf, rew_buf, done_buf, val_buf, valid_buf = (torch.zeros((args.num_steps, K)) for _ in range(5))
    obs, _ = envs.reset(seed=args.seed)
    obs = torch.as_tensor(obs)
    resetting = np.zeros(K, dtype=bool)  # the next step resets these slots (their action is ignored)
    returns: list[float] = []
    decisions, start = 0, time.perf_counter()
    updates = max(1, args.total_timesteps // (args.num_steps * K))
    for update in range(updates):
        for t in range(args.num_steps):
            with torch.no_grad():
                action, logp, _, value = agent.act(obs)
            obs_buf[t], act_buf[t], logp_buf[t], val_buf[t] = obs, action, logp, value
            valid_buf[t] = torch.as_tensor(~resetting, dtype=torch.float32)
            nxt, reward, term, trunc, infos = envs.step(action.clamp(-1.0, 1.0).numpy())
            reward = torch.as_tensor(reward, dtype=torch.float32)
            nxt = torch.as_tensor(nxt)
            if trunc.any():  # bootstrap a truncation from its last observation (the one just returned)
                with torch.no_grad():
                    reward = reward + args.gamma * torch.as_tensor(trunc & ~term) * agent.value(nxt)
            rew_buf[t], done_buf[t] = reward, torch.as_tensor(term | trunc, dtype=torch.float32)
            if "episode" in infos:
                returns.extend(infos["episode"]["r"][infos["_episode"]].tolist())
            resetting = term | trunc
            obs = nxt
            decisions += int((valid_buf[t] > 0).sum())

        with torch.no_grad():  # GAE; a done step does not look past itself
            adv = torch.zeros_like(rew_buf)
            last, next_value = torch.zeros(K), agent.value(obs)
            for t in reversed(range(args.num_steps)):
                nonterminal = 1.0 - done_buf[t]
                nv = next_value if t == args.num_steps - 1 else val_buf[t + 1]
                delta = rew_buf[t] + args.gamma * nv * nonterminal - val_buf[t]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                adv[t] = last
            ret = adv + val_buf

        b = {k: v.reshape(-1, *v.shape[2:]) for k, v in dict(obs=obs_buf, act=act_buf, logp=logp_buf, adv=adv,
                                                             ret=ret, valid=valid_buf).items()}  # fmt: skip
        idx = torch.nonzero(b["valid"] > 0).squeeze(-1)
        mb = max(1, len(idx) // args.num_minibatches)
        for _ in range(args.update_epochs):
            perm = idx[torch.randperm(len(idx))]
            for i in range(0, len(perm), mb):
                j = perm[i : i + mb]
                _, logp, entropy, value = agent.act(b["obs"][j], b["act"][j])
                ratio = (logp - b["logp"][j]).exp()
                a = b["adv"][j]
                a = (a - a.mean()) / (a.std() + 1e-8) if len(j) > 1 else a
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                v_loss = 0.5 * ((value - b["ret"][j]) ** 2).mean()
                loss = pg + args.vf_coef * v_loss - args.ent_coef * entropy.mean()
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optim.step()
        recent = returns[-50:]
        print(
            f"update {update + 1}/{updates}  decisions {decisions}  "
            f"{decisions / (time.perf_counter() - start):,.0f} decisions/s  "
            f"episode return (one UAV, last {len(recent)}) {np.mean(recent) if recent else float('nan'):.2f}",
            flush=True,
        )
    envs.close()
    return {"decisions": decisions, "episodes": len(returns), "mean_return": float(np.mean(returns or [np.nan]))}


if __name__ == "__main__":
    main(parse_args())
