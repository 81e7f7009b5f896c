"""The titanrl Python module against its C++ core and its contract (run by ctest with
/usr/bin/python3; PYTHONPATH, TITANRL_BINARY, TITANRL_ENV_ROLLOUT and TITANRL_SOURCE_DIR
come from CMake)."""
import csv
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import numpy as np

import titanrl

SOURCE = os.environ.get("TITANRL_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
BINARY = os.environ.get("TITANRL_BINARY", os.path.join(SOURCE, "build", "titanrl"))
ROLLOUT = os.environ.get("TITANRL_ENV_ROLLOUT", os.path.join(SOURCE, "build", "env_rollout"))
LANDING = os.path.join(SOURCE, "configs", "ddpg_landing.toml")
BOOK = os.path.join(SOURCE, "configs", "ddpg_book.toml")
POLICY = os.path.join(SOURCE, "models", "ddpg_landing", "policy.pt")


def fixed_action(space, k):
    """The action sequence of tests/python/env_rollout.cpp."""
    mult = [37, 53]
    return np.array([space.low[j] + (space.high[j] - space.low[j]) * float((mult[j] * k) % 101) / 100.0
                     for j in range(space.shape[0])])


class EnvironmentTest(unittest.TestCase):
    def test_spaces_and_the_step_contract(self):
        env = titanrl.LanderEnv(LANDING)
        self.assertEqual(env.observation_space.shape, (5,))
        self.assertEqual(env.action_space.shape, (2,))
        self.assertEqual(env.observation_space.dtype, np.float64)
        np.testing.assert_allclose(env.action_space.high, [np.pi / 4, 400.0])
        self.assertEqual(env.observation_names, ["r_km", "ur_kms", "ut_kms", "aero_acceleration_ms2",
                                                 "propellant_left_fraction"])
        obs, info = env.reset(seed=3)
        self.assertEqual(obs.shape, (5,))
        self.assertEqual(obs.dtype, np.float64)
        self.assertEqual(set(info), {"case"})
        obs, reward, terminated, truncated, info = env.step(np.array([0.5, 100.0]))
        self.assertIsInstance(reward, float)
        self.assertIsInstance(terminated, bool)
        self.assertIsInstance(truncated, bool)
        for key in ("reward_terms", "interval_s", "heat", "time_s", "end", "alpha_rad", "thrust_n"):
            self.assertIn(key, info)
        self.assertAlmostEqual(sum(info["reward_terms"].values()), reward, places=12)
        self.assertEqual(info["interval_s"], 10.0)
        env.close()
        self.assertIsNone(env.render())

    def test_rollout_equals_the_cpp_environment_bit_for_bit(self):
        # the nominal model on both sides (env_rollout flies LanderEnv::Reset(seed) alone)
        for config, overrides in ((LANDING, {"training.dispersed_fraction": 0.0}),
                                  (BOOK, {"environment.initial_altitude_spread_km": 4.0})):
            args = [ROLLOUT, config, "11"] + ["%s=%s" % (k, v) for k, v in overrides.items()]
            lines = subprocess.run(args, capture_output=True, text=True, check=True).stdout.splitlines()
            env = titanrl.LanderEnv(config, overrides=overrides)
            obs, _ = env.reset(seed=11)
            self.assertEqual([float(v) for v in lines[0].split()[1:]], list(obs))
            width = len(obs)
            for k, line in enumerate(lines[1:]):
                fields = line.split()[1:]
                obs, reward, terminated, truncated, info = env.step(fixed_action(env.action_space, k))
                self.assertEqual([float(v) for v in fields[:width]], list(obs), "step %d" % k)
                self.assertEqual(float(fields[width]), reward, "step %d" % k)
                self.assertEqual((fields[width + 1], fields[width + 2]), (str(int(terminated)), str(int(truncated))))
                self.assertEqual(fields[width + 3], info["end"] or "-")
            self.assertTrue(terminated or truncated)
            self.assertGreater(len(lines), 50)

    def test_a_seed_repeats_the_episode_and_another_seed_does_not(self):
        spread = {"environment.initial_altitude_spread_km": 5.0, "environment.along_track_speed_spread": 0.001}
        a, b = titanrl.LanderEnv(LANDING, spread), titanrl.LanderEnv(LANDING, spread)
        self.assertTrue(np.array_equal(a.reset(seed=5)[0], b.reset(seed=5)[0]))
        self.assertFalse(np.array_equal(a.reset(seed=5)[0], a.reset(seed=6)[0]))
        # without a seed, the stream goes on: two resets differ, and repeat after the same seed
        a.reset(seed=9)
        first, second = a.reset()[0], a.reset()[0]
        self.assertFalse(np.array_equal(first, second))
        b.reset(seed=9)
        self.assertTrue(np.array_equal(first, b.reset()[0]))

    def test_every_observation_of_an_episode_lies_in_the_observation_space(self):
        env = titanrl.LanderEnv(LANDING, overrides={"training.dispersed_fraction": 0.0})
        obs, _ = env.reset(seed=2)
        space = env.observation_space
        terminated = truncated = False
        while not (terminated or truncated):
            self.assertTrue(np.all(obs >= space.low) and np.all(obs <= space.high), obs)
            obs, _, terminated, truncated, info = env.step(np.array([0.7, 0.0]))
            self.assertFalse(info["action_clipped"])
        self.assertEqual(info["end"], "touchdown")
        # the touchdown state, found within the integrator's altitude tolerance
        self.assertTrue(np.all(obs >= space.low) and np.all(obs <= space.high), obs)

    def test_a_seed_draws_the_training_dispersions_not_the_evaluation_cases(self):
        env = titanrl.LanderEnv(LANDING)  # training.dispersed_fraction = 0.75
        cases = [env.reset(seed=k)[1]["case"] for k in range(60)]
        drawn = [c for c in cases if c is not None]
        # 0.75 of 60 episodes: 45 expected; 30-57 holds with probability above 0.9999
        self.assertGreaterEqual(len(drawn), 30)
        self.assertLessEqual(len(drawn), 57)
        tables = {c["atmosphere_table"] for c in drawn}
        self.assertGreater(len(tables), 1)
        for c in drawn:
            self.assertGreaterEqual(c["density_scale"], 0.9)
            self.assertLessEqual(c["density_scale"], 1.1)
            self.assertLessEqual(abs(c["mass_kg"] / 2000.0 - 1.0), 0.05 + 1e-12)
        # the episode flies its case: the same start as the case given explicitly
        k = next(i for i, c in enumerate(cases) if c is not None)
        obs, info = env.reset(seed=k)
        again, _ = titanrl.LanderEnv(LANDING).reset(options={"case": info["case"]})
        self.assertTrue(np.array_equal(obs, again))
        # a seed repeats its draws; the stream goes on without one
        other = titanrl.LanderEnv(LANDING)
        self.assertEqual(other.reset(seed=k)[1]["case"], info["case"])
        self.assertEqual(other.reset()[1]["case"], env.reset()[1]["case"])
        # never the report's cases (the evaluation stream)
        report = {(c["density_scale"], c["mass_kg"]) for c in titanrl.evaluation_cases(LANDING, n=200)}
        self.assertFalse(report & {(c["density_scale"], c["mass_kg"]) for c in drawn})
        # without dispersions every episode is nominal
        nominal = titanrl.LanderEnv(LANDING, overrides={"training.dispersed_fraction": 0.0})
        self.assertTrue(all(nominal.reset(seed=k)[1]["case"] is None for k in range(10)))

    def test_errors_are_value_errors_with_the_cli_message_and_a_finished_episode_refuses_a_step(self):
        with self.assertRaisesRegex(ValueError, r"environment.max_steps = -3: must be in \[1, 1e7\]"):
            titanrl.LanderEnv(LANDING, overrides={"environment.max_steps": -3})
        with self.assertRaisesRegex(ValueError, "nonsense"):
            titanrl.LanderEnv(LANDING, overrides={"environment.nonsense": 1})
        with self.assertRaisesRegex(ValueError, "file does not exist"):
            titanrl.LanderEnv("/nonexistent.toml")
        env = titanrl.LanderEnv(LANDING, overrides={"environment.max_steps": 2, "environment.step_limit_penalty": 0})
        env.reset(seed=1)
        with self.assertRaisesRegex(ValueError, "action size"):
            env.step([0.1])
        env.step([0.1, 0.0])
        _, _, terminated, truncated, info = env.step([0.1, 0.0])
        self.assertTrue(truncated)
        self.assertFalse(terminated)
        self.assertEqual(info["end"], "step_limit")
        with self.assertRaisesRegex(RuntimeError, "call reset"):
            env.step([0.1, 0.0])
        with self.assertRaisesRegex(ValueError, "case.mass_kg"):
            env.reset(options={"case": {"mass_kg": -1.0}})

    def test_cases_with_unknown_keys_or_wrong_types_are_errors_naming_the_field(self):
        env = titanrl.LanderEnv(LANDING)
        with self.assertRaisesRegex(ValueError, "case key = densty_scale: must be one of .*density_scale"):
            env.reset(options={"case": {"densty_scale": 1.1}})
        for value in ("heavy", None, [1.0], True):
            with self.assertRaisesRegex(ValueError, "case.mass_kg = .*must be a number"):
                env.reset(options={"case": {"mass_kg": value}})
        with self.assertRaisesRegex(ValueError, "case.atmosphere_table = 3: must be a string"):
            env.reset(options={"case": {"atmosphere_table": 3}})
        with self.assertRaisesRegex(ValueError, "case key = 1: must be a string"):
            env.reset(options={"case": {1: 2.0}})
        # a case from evaluation_cases() is accepted whole (its scenario and index included)
        case = titanrl.evaluation_cases("ddpg_landing", n=1)[0]
        obs, _ = env.reset(options={"case": case})
        self.assertEqual(obs.shape, (5,))

    def test_paths_with_a_nul_byte_are_refused(self):
        with self.assertRaisesRegex(ValueError, "must not contain a NUL byte"):
            titanrl.load_policy(POLICY + "\x00.txt")
        with self.assertRaisesRegex(ValueError, "must not contain a NUL byte"):
            titanrl.LanderEnv(LANDING + "\x00.bak")
        with self.assertRaisesRegex(ValueError, "must not contain a NUL byte"):
            titanrl.atmosphere("yelle1997_avg\x00", [0.0])

    def test_an_override_holding_a_newline_is_one_string_value(self):
        # a Python value is written as one TOML value: the newline is inside a string, never a
        # second key, and a string is not a number
        with self.assertRaisesRegex(ValueError, "simulation.t_end_s = .*must be a number"):
            titanrl.simulate(None, {"simulation.t_end_s": "100\nvehicle.mass_kg=-5"})

    def test_gymnasium_registration_and_env_checker_where_gymnasium_is_installed(self):
        try:
            import gymnasium
            from gymnasium.utils.env_checker import check_env
        except ImportError:
            self.skipTest("gymnasium is not installed (not in Debian bookworm)")
        titanrl.register()
        env = gymnasium.make("titanrl/Landing-v0")
        check_env(env.unwrapped)
        gymnasium.make("titanrl/LandingBook-v0").reset(seed=1)


class VectorTest(unittest.TestCase):
    def test_vector_steps_equal_single_environments_and_reset_automatically(self):
        overrides = {"environment.max_steps": 7, "environment.step_limit_penalty": 0,
                     "environment.initial_altitude_spread_km": 2.0}
        vec = titanrl.VectorLanderEnv(3, LANDING, overrides)
        singles = [titanrl.LanderEnv(LANDING, overrides) for _ in range(3)]
        obs, _ = vec.reset(seed=20)
        self.assertEqual(obs.shape, (3, 5))
        for k, env in enumerate(singles):
            self.assertTrue(np.array_equal(obs[k], env.reset(seed=20 + k)[0]))
        actions = np.array([[0.2, 0.0], [0.4, 100.0], [0.7, 400.0]])
        for step in range(7):
            obs, rewards, terminated, truncated, info = vec.step(actions)
            for k, env in enumerate(singles):
                o, r, term, trunc, i = env.step(actions[k])
                self.assertEqual(r, rewards[k])
                self.assertTrue(np.array_equal(o, info["final_observation"][k]))
        self.assertTrue(truncated.all())
        self.assertEqual(info["end"], ["step_limit"] * 3)
        # Stable-Baselines3's per-environment terminal observations, and no action clipped
        for k in range(3):
            self.assertTrue(np.array_equal(info["terminal_observation"][k], info["final_observation"][k]))
        self.assertFalse(info["action_clipped"].any())
        # the returned observations start the next episodes (drawn from the continuing streams)
        self.assertTrue(np.all(np.abs(obs[:, 2] - 1.7671) < 0.01))
        self.assertFalse(np.array_equal(obs, info["final_observation"]))
        # an environment still flying has no terminal observation; a clipped action is flagged
        _, _, _, _, info = vec.step(np.array([[2.0, 0.0], [0.4, 100.0], [0.7, 900.0]]))
        self.assertEqual(info["terminal_observation"], [None, None, None])
        self.assertEqual(list(info["action_clipped"]), [True, False, True])
        with self.assertRaisesRegex(ValueError, "actions shape"):
            vec.step(np.zeros((2, 2)))

    def test_the_gil_is_released_while_the_environments_step(self):
        # with a switch interval of 60 s, a thread that holds the GIL keeps it until it blocks:
        # this thread wakes while the stepper is inside step() only if step() released it
        vec = titanrl.VectorLanderEnv(1024, LANDING)
        vec.reset(seed=1)
        actions = np.tile([0.5, 100.0], (1024, 1))
        inside, returned = threading.Event(), threading.Event()

        def stepper():
            inside.set()
            for _ in range(3):
                vec.step(actions)
            returned.set()

        interval = sys.getswitchinterval()
        sys.setswitchinterval(60.0)
        try:
            thread = threading.Thread(target=stepper)
            thread.start()
            inside.wait()
            woke_inside_step = not returned.is_set()
            thread.join()
        finally:
            sys.setswitchinterval(interval)
        self.assertTrue(woke_inside_step)
        self.assertTrue(returned.is_set())

    def test_two_threads_stepping_and_resetting_one_vector_environment(self):
        vec = titanrl.VectorLanderEnv(16, LANDING)
        vec.reset(seed=1)
        errors = []

        def step():
            try:
                for _ in range(1500):
                    obs, *_ = vec.step(np.tile([0.6, 150.0], (16, 1)))
                    if not np.all(np.isfinite(obs)):
                        errors.append("a non-finite observation")
            except Exception as e:  # a failure inside the thread fails the test
                errors.append(repr(e))

        def reset():
            try:
                for k in range(300):
                    vec.reset(seed=k)
            except Exception as e:
                errors.append(repr(e))

        threads = [threading.Thread(target=f) for f in (step, step, reset)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(errors, [])
        # the environment still steps as one that was never shared
        obs, rewards, *_ = vec.step(np.tile([0.6, 150.0], (16, 1)))
        self.assertEqual(obs.shape, (16, 5))

    def test_non_finite_actions_are_errors_naming_the_action(self):
        env = titanrl.LanderEnv(LANDING)
        env.reset(seed=1)
        for bad, name in (([np.nan, 100.0], "action alpha_rad"), ([0.5, np.inf], "action thrust_n"),
                          ([-np.inf, 0.0], "action alpha_rad")):
            with self.assertRaisesRegex(ValueError, name + " = .*must be finite"):
                env.step(np.array(bad))
        env.step(np.array([0.5, 100.0]))  # the episode goes on after a refused action
        vec = titanrl.VectorLanderEnv(3, LANDING)
        first, _ = vec.reset(seed=4)
        actions = np.tile([0.5, 100.0], (3, 1))
        actions[2, 1] = np.nan
        with self.assertRaisesRegex(ValueError, "actions row 2: action thrust_n = nan"):
            vec.step(actions)
        # no environment stepped: the next step equals a fresh vector's first
        fresh = titanrl.VectorLanderEnv(3, LANDING)
        fresh.reset(seed=4)
        actions[2, 1] = 100.0
        self.assertTrue(np.array_equal(vec.step(actions)[0], fresh.step(actions)[0]))


class SimulatorAndToolsTest(unittest.TestCase):
    def test_simulate_equals_the_cli_summary(self):
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([BINARY, "--log-level", "warn", "simulate", "--config", LANDING, "--plot-format", "none",
                            "--out", d + "/s"], check=True, capture_output=True)
            with open(d + "/s/summary.json") as f:
                cli = json.load(f)
        py = titanrl.simulate(LANDING)
        for key in ("wall_time_s", "wall_s"):
            cli.pop(key, None)
            py["summary"].pop(key, None)
        self.assertEqual(cli, py["summary"])
        t = py["trajectory"]
        self.assertAlmostEqual(t["altitude_km"][0], 300.0)
        self.assertEqual(len(t["t_s"]), len(t["speed_ms"]))
        # the ground flown grows along the glide and ends where the summary says
        self.assertEqual(t["downrange_km"][0], 0.0)
        self.assertTrue(all(b >= a for a, b in zip(t["downrange_km"], t["downrange_km"][1:])))
        self.assertEqual(t["downrange_km"][-1], py["summary"]["downrange_km"])

    def test_simulate_with_controls_and_bad_controls(self):
        out = titanrl.simulate(None, {"simulation.initial_altitude_km": 100.0}, controls=[[0.0, 0.0, 0.0]])
        self.assertEqual(out["summary"]["status"], "touchdown")
        with self.assertRaisesRegex(ValueError, "controls"):
            titanrl.simulate(None, controls=[[5.0, 0.0, 0.0]])
        with self.assertRaisesRegex(ValueError, "controls row 1 alpha_rad = 3: must be finite and within"):
            titanrl.simulate(None, controls=[[0.0, 3.0, 0.0]])
        with self.assertRaisesRegex(ValueError, "controls row 2 thrust_n = 2000000: must be finite and in"):
            titanrl.simulate(None, controls=[[0.0, 0.0, 0.0], [10.0, 0.0, 2e6]])

    def test_sample_interval_must_be_positive_and_finite(self):
        for bad in (-1.0, float("nan"), float("inf")):
            with self.assertRaisesRegex(ValueError, "sample_interval_s = .*must be a finite number >= 0"):
                titanrl.simulate(None, {"simulation.t_end_s": 100.0}, sample_interval_s=bad)
        out = titanrl.simulate(None, {"simulation.t_end_s": 100.0}, sample_interval_s=50.0)
        self.assertEqual(list(out["trajectory"]["t_s"]), [0.0, 50.0, 100.0])
        out = titanrl.simulate(None, {"simulation.t_end_s": 100.0}, sample_interval_s=0.0)
        self.assertEqual(list(out["trajectory"]["t_s"]), [0.0, 100.0])

    def test_atmosphere_matches_the_table_at_its_rows(self):
        a = titanrl.atmosphere("yelle1997_avg", [0.0, 100.0])
        self.assertAlmostEqual(a["density_kgm3"][0], 5.43503)
        self.assertAlmostEqual(a["temperature_k"][1], 142.06)
        with self.assertRaisesRegex(ValueError, "atmosphere.table"):
            titanrl.atmosphere("nope", [0.0])

    def test_policy_from_python_matches_the_cli(self):
        policy = titanrl.load_policy(POLICY)
        self.assertEqual(policy.action_names, ["alpha_rad", "thrust_n"])
        state = np.array([2600.0, -0.01, 0.5, 0.3, 0.8])
        action = policy(state)
        cli = subprocess.run([BINARY, "policy", POLICY, "--state"] + ["%r" % v for v in state],
                             capture_output=True, text=True, check=True).stdout
        self.assertIn("%.4f rad" % action[0], cli)
        batch = policy(np.stack([state, state]))
        self.assertEqual(batch.shape, (2, 2))
        with self.assertRaisesRegex(ValueError, "observes 5 values"):
            policy(np.array([2600.0, -0.01, 0.5]))

    def test_evaluation_cases_are_the_reports_cases(self):
        cases = titanrl.evaluation_cases(LANDING, seed=7, n=3)
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([BINARY, "--log-level", "warn", "evaluate", "--policy", POLICY, "--config", LANDING,
                            "--baseline", os.path.join(SOURCE, "models", "optimal_landing", "solution.json"),
                            "--scenarios", "dispersed", "--episodes", "3", "--seed", "7", "--plot-format", "none",
                            "--contenders", "policy,open_loop",
                            "--out", d + "/e"], check=True, capture_output=True)
            with open(d + "/e/flights.csv") as f:
                rows = [r for r in csv.DictReader(f) if r["contender"] == "policy"]
        self.assertEqual(len(rows), 3)
        for case, row in zip(cases, rows):
            self.assertEqual(case["index"], int(row["case"]))
            self.assertEqual(case["atmosphere_table"], row["atmosphere_table"])
            for key in ("density_scale", "mass_kg", "cd0", "initial_altitude_km", "along_track_scale"):
                self.assertAlmostEqual(case[key], float(row[key]), delta=1e-9 * max(1.0, abs(case[key])))

    def test_the_python_evaluation_example_matches_the_evaluator(self):
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([BINARY, "--log-level", "warn", "evaluate", "--policy", POLICY, "--config", LANDING,
                            "--baseline", os.path.join(SOURCE, "models", "optimal_landing", "solution.json"),
                            "--scenarios", "dispersed", "--episodes", "60", "--plot-format", "none",
                            "--contenders", "policy,open_loop",
                            "--out", d + "/e"], check=True, capture_output=True)
            try:
                import torch  # noqa: F401 (the example loads the policy with PyTorch)
            except ImportError:
                self.skipTest("python3-torch is not installed")
            run = subprocess.run(["/usr/bin/python3", os.path.join(SOURCE, "tools", "examples", "evaluate_policy.py"),
                                  "--policy", POLICY, "--config", LANDING, "--cases", "60",
                                  "--compare", d + "/e/flights.csv"], capture_output=True, text=True)
        self.assertEqual(run.returncode, 0, run.stdout + run.stderr)
        self.assertIn("0 case(s) differ", run.stdout)


if __name__ == "__main__":
    unittest.main()
