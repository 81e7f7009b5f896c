#!/usr/bin/env python3
"""Trains a small TD3 policy in plain PyTorch on VectorLanderEnv, exports it with the policy
file contract, and judges it with `titanrl evaluate`: the whole loop from Python.

    PYTHONPATH=build/python /usr/bin/python3 tools/examples/train_td3.py --seconds 60 --out runs/td3

It trains on reset(seed=...)'s episodes (the config's training dispersions, never the report's
cases) for --seconds of wall time, writes OUT/policy.pt (TorchScript: forward maps raw
observations to physical actions, metadata() the contract's JSON, the config included) and
runs `titanrl evaluate --policy OUT/policy.pt --cases N --out OUT/evaluation`. A minute
teaches it little (the C++ trainer's demonstrations and selection are what make a soft
landing in minutes); the point is the loop: environment, learner, export, evaluation.
"""
import argparse
import copy
import json
import os
import subprocess
import sys
import time

import numpy as np
import torch

import titanrl

HIDDEN = 128


class Actor(torch.nn.Module):
    """Raw observations -> physical actions: normalisation, 2 x 128 ReLU, tanh, scaling."""

    def __init__(self, obs_mean, obs_scale, low, high, metadata):
        super().__init__()
        n_obs, n_act = len(obs_mean), len(low)
        self.register_buffer("obs_mean", torch.tensor(obs_mean, dtype=torch.float32))
        self.register_buffer("obs_scale", torch.tensor(obs_scale, dtype=torch.float32))
        self.register_buffer("act_mid", torch.tensor((high + low) / 2.0, dtype=torch.float32))
        self.register_buffer("act_half", torch.tensor((high - low) / 2.0, dtype=torch.float32))
        self.register_buffer("act_low", torch.tensor(low, dtype=torch.float32))
        self.register_buffer("act_high", torch.tensor(high, dtype=torch.float32))
        self.net = torch.nn.Sequential(torch.nn.Linear(n_obs, HIDDEN), torch.nn.ReLU(),
                                       torch.nn.Linear(HIDDEN, HIDDEN), torch.nn.ReLU(),
                                       torch.nn.Linear(HIDDEN, n_act), torch.nn.Tanh())
        self.metadata_json = metadata

    def unit(self, observation: torch.Tensor) -> torch.Tensor:
        """Actions in [-1, 1] (what the critic sees)."""
        x = (observation.to(torch.float32) - self.obs_mean) / self.obs_scale
        return self.net(x)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        # clamped: float32 rounding of mid + half must not step outside the bounds
        action = self.act_mid + self.act_half * self.unit(observation)
        return torch.max(torch.min(action, self.act_high), self.act_low)

    @torch.jit.export
    def metadata(self) -> str:
        return self.metadata_json


class Critic(torch.nn.Module):
    def __init__(self, n_obs, n_act, obs_mean, obs_scale):
        super().__init__()
        self.obs_mean = torch.tensor(obs_mean, dtype=torch.float32)
        self.obs_scale = torch.tensor(obs_scale, dtype=torch.float32)
        self.net = torch.nn.Sequential(torch.nn.Linear(n_obs + n_act, HIDDEN), torch.nn.ReLU(),
                                       torch.nn.Linear(HIDDEN, HIDDEN), torch.nn.ReLU(),
                                       torch.nn.Linear(HIDDEN, 1))

    def forward(self, observation, unit_action):
        x = (observation - self.obs_mean) / self.obs_scale
        return self.net(torch.cat([x, unit_action], dim=1))


def observation_scales(vec, seed):
    """Mean and spread of the observations of a few random episodes' steps."""
    rng = np.random.default_rng(seed)
    obs, _ = vec.reset(seed=seed)
    rows = [obs]
    low, high = vec.single_action_space.low, vec.single_action_space.high
    for _ in range(200):
        obs, _, _, _, _ = vec.step(rng.uniform(low, high, size=(vec.num_envs, len(low))))
        rows.append(obs)
    rows = np.concatenate(rows)
    return rows.mean(axis=0), np.maximum(rows.std(axis=0), 1e-6)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="ddpg_landing")
    parser.add_argument("--seconds", type=float, default=60.0, help="training wall time")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cases", type=int, default=100, help="dispersed cases of the evaluation")
    parser.add_argument("--out", default="runs/td3")
    parser.add_argument("--binary", default=os.path.join("build", "titanrl"))
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    rng = np.random.default_rng(args.seed)

    vec = titanrl.VectorLanderEnv(args.envs, args.config)
    single = titanrl.LanderEnv(args.config)
    low, high = vec.single_action_space.low, vec.single_action_space.high
    n_obs, n_act = vec.single_observation_space.shape[0], len(low)
    mean, scale = observation_scales(vec, args.seed)

    metadata = json.dumps({
        "format": "titanrl-policy",
        "observation": {"names": single.observation_names, "dtype": "float32 or float64",
                        "shape": [-1, n_obs]},
        "actions": [{"name": name, "low": float(lo), "high": float(hi)}
                    for name, lo, hi in zip(["alpha_rad", "thrust_n"], low, high)],
        "algorithm": "td3 (tools/examples/train_td3.py)",
        "seed": args.seed,
        "config_toml": single.config_toml,
    })
    actor = Actor(mean, scale, low, high, metadata)
    critics = [Critic(n_obs, n_act, mean, scale) for _ in range(2)]
    actor_target, critic_targets = copy.deepcopy(actor), [copy.deepcopy(c) for c in critics]
    actor_opt = torch.optim.Adam(actor.parameters(), lr=1e-4)
    critic_opt = torch.optim.Adam([p for c in critics for p in c.parameters()], lr=1e-3)

    capacity, size, at = 200_000, 0, 0
    buf_obs = np.zeros((capacity, n_obs), np.float32)
    buf_act = np.zeros((capacity, n_act), np.float32)
    buf_rew = np.zeros(capacity, np.float32)
    buf_next = np.zeros((capacity, n_obs), np.float32)
    buf_done = np.zeros(capacity, np.float32)

    gamma, tau, batch, noise = 0.99, 5e-3, 128, 0.2
    obs, _ = vec.reset(seed=args.seed)
    start, steps, updates, episodes, soft = time.time(), 0, 0, 0, 0
    while time.time() - start < args.seconds:
        with torch.no_grad():
            unit = actor.unit(torch.as_tensor(obs, dtype=torch.float32)).numpy()
        unit = np.clip(unit + noise * rng.standard_normal(unit.shape), -1.0, 1.0)
        action = (high + low) / 2.0 + (high - low) / 2.0 * unit
        next_obs, reward, terminated, truncated, info = vec.step(action)
        final = info["final_observation"]  # the true next state where an episode ended
        for k in range(args.envs):
            buf_obs[at], buf_act[at], buf_rew[at] = obs[k], unit[k], reward[k]
            buf_next[at], buf_done[at] = final[k], float(terminated[k])
            at, size = (at + 1) % capacity, min(size + 1, capacity)
            if terminated[k] or truncated[k]:
                episodes += 1
                soft += int(info["end"][k] == "touchdown" and
                            info["touchdown_vertical_ms"][k] <= 1.5 and
                            info["touchdown_horizontal_ms"][k] <= 3.0)
        obs, steps = next_obs, steps + args.envs
        if size < 1000:
            continue
        for _ in range(args.envs // 4):  # one update per four environment steps
            idx = rng.integers(0, size, batch)
            o, a, r = (torch.as_tensor(buf_obs[idx]), torch.as_tensor(buf_act[idx]),
                       torch.as_tensor(buf_rew[idx]))
            o2, d = torch.as_tensor(buf_next[idx]), torch.as_tensor(buf_done[idx])
            with torch.no_grad():
                a2 = (actor_target.unit(o2) + (0.2 * torch.randn_like(a)).clamp(-0.5, 0.5)).clamp(-1, 1)
                q2 = torch.min(critic_targets[0](o2, a2), critic_targets[1](o2, a2)).squeeze(1)
                target = r + gamma * (1.0 - d) * q2
            loss = sum(((c(o, a).squeeze(1) - target) ** 2).mean() for c in critics)
            critic_opt.zero_grad()
            loss.backward()
            critic_opt.step()
            updates += 1
            if updates % 2 == 0:  # delayed policy updates
                actor_loss = -critics[0](o, actor.unit(o)).mean()
                actor_opt.zero_grad()
                actor_loss.backward()
                actor_opt.step()
                with torch.no_grad():
                    for net, tgt in [(actor, actor_target)] + list(zip(critics, critic_targets)):
                        for p, q in zip(net.parameters(), tgt.parameters()):
                            q.mul_(1.0 - tau).add_(tau * p)
    print("trained %.0f s: %d environment steps, %d updates, %d episodes (%d soft)"
          % (time.time() - start, steps, updates, episodes, soft))

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "policy.pt")
    torch.jit.script(actor).save(path + ".tmp")
    os.replace(path + ".tmp", path)
    print("wrote", path)
    evaluation = os.path.join(args.out, "evaluation")
    command = [args.binary, "evaluate", "--policy", path, "--cases", str(args.cases),
               "--plot-format", "none", "--out", evaluation]
    print(" ".join(command))
    sys.stdout.flush()
    return subprocess.run(command).returncode


if __name__ == "__main__":
    sys.exit(main())
