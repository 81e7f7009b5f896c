#!/usr/bin/env python3
"""Flies an exported policy (loaded with PyTorch) on the dispersed cases of `titanrl evaluate`
from Python, in the evaluator's lockstep groups of 50 cases, and prints the success rate; with
--compare FLIGHTS_CSV it checks every case's outcome against the evaluator's flights.csv.

    PYTHONPATH=build/python /usr/bin/python3 tools/examples/evaluate_policy.py \\
        --policy models/ddpg_landing/policy.pt --config configs/ddpg_landing.toml --cases 100
"""
import argparse
import csv
import sys

import numpy as np
import torch

import titanrl


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=titanrl.config_path("models/ddpg_landing/policy.pt"))
    parser.add_argument("--config", default="ddpg_landing")
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--seed", type=int, default=None, help="default: the config's evaluation.seed")
    parser.add_argument("--compare", help="flights.csv of `titanrl evaluate --scenarios dispersed` on the same cases")
    args = parser.parse_args()

    torch.set_num_threads(1)  # as the evaluator runs its policy
    policy = torch.jit.load(args.policy)
    cases = titanrl.evaluation_cases(args.config, seed=args.seed, n=args.cases)
    envs = [titanrl.LanderEnv(args.config) for _ in cases]
    obs = [env.reset(options={"case": case})[0] for env, case in zip(envs, cases)]
    done = [False] * len(cases)
    end, soft = [""] * len(cases), [False] * len(cases)
    with torch.no_grad():
        while not all(done):
            # one batched forward per lockstep group of 50 consecutive cases, as the evaluator does
            active, rows = [], []
            for group in sorted({(c["index"] - 1) // 50 for c in cases}):
                members = [k for k in range(len(cases)) if not done[k] and (cases[k]["index"] - 1) // 50 == group]
                if members:
                    active += members
                    rows.append(policy(torch.from_numpy(np.stack([obs[k] for k in members]))).double().numpy())
            actions = np.concatenate(rows)
            for row, k in enumerate(active):
                obs[k], _, terminated, truncated, info = envs[k].step(actions[row])
                if terminated or truncated:
                    done[k] = True
                    end[k] = info["end"]
                    soft[k] = bool(info.get("soft_landing", False))
    successes = sum(soft)
    print("%d of %d dispersed cases landed softly (%.1f %%)" % (successes, len(cases), 100.0 * successes / len(cases)))
    if args.compare:
        rows = [r for r in csv.DictReader(open(args.compare)) if r["contender"] == "policy" and r["scenario"] == "dispersed"]
        reference = {int(r["case"]): r["success"] == "1" for r in rows}
        differ = [c["index"] for c, s in zip(cases, soft) if reference.get(c["index"]) != s]
        print("evaluator: %d of %d; %d case(s) differ%s" % (sum(reference.values()), len(reference), len(differ),
                                                           (": %s" % differ[:10]) if differ else ""))
        return 1 if differ or len(reference) != len(cases) else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
