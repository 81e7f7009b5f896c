#!/usr/bin/env python3
"""Uniformly random actions in the landing environment, through the Gymnasium API.

    PYTHONPATH=build/python /usr/bin/python3 tools/examples/random_agent.py [--episodes 5]
"""
import argparse

import titanrl


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--config", default="ddpg_landing")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    env = titanrl.LanderEnv(args.config)
    env.action_space.seed(args.seed)
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed + episode)
        total, steps = 0.0, 0
        while True:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total += reward
            steps += 1
            if terminated or truncated:
                break
        speeds = ""
        if info["end"] == "touchdown":
            speeds = ", touchdown %.2f m/s down, %.2f m/s along" % (info["touchdown_vertical_ms"],
                                                                    info["touchdown_horizontal_ms"])
        print("episode %d: %s after %d steps, %.0f s, return %.3f%s" % (episode + 1, info["end"], steps,
                                                                       info["time_s"], total, speeds))
    env.close()


if __name__ == "__main__":
    main()
