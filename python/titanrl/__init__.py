"""titanrl in Python: the C++ landing environment with the Gymnasium API, a vector of them
stepped in C++, the simulator, Titan's atmosphere tables, exported policies and the
evaluator's dispersed cases.

    import titanrl
    env = titanrl.LanderEnv("configs/ddpg_landing.toml", overrides={"training.seed": 3})
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step([0.5, 200.0])

Bad input raises ValueError with the command line's one-line message. With gymnasium
installed, the spaces are gymnasium.spaces.Box and titanrl.register() adds
"titanrl/Landing-v0" and "titanrl/LandingBook-v0" to gymnasium.make.
"""

import json
import os

import numpy as np

from . import _titanrl
from ._paths import SOURCE_DIR

__all__ = ["LanderEnv", "VectorLanderEnv", "Box", "simulate", "atmosphere", "load_policy",
           "evaluation_cases", "register", "config_path", "InputError"]

InputError = _titanrl.InputError

try:  # the real spaces where gymnasium is installed
    import gymnasium as _gym
    from gymnasium.spaces import Box as _GymBox
except ImportError:  # gymnasium is not in Debian bookworm
    _gym = None
    _GymBox = None


class Box:
    """A box space with low, high, shape and dtype (gymnasium.spaces.Box's fields)."""

    def __init__(self, low, high, dtype=np.float64):
        self.low = np.asarray(low, dtype=dtype)
        self.high = np.asarray(high, dtype=dtype)
        self.shape = self.low.shape
        self.dtype = np.dtype(dtype)
        self._rng = np.random.default_rng()

    def seed(self, seed=None):
        self._rng = np.random.default_rng(seed)
        return [seed]

    def sample(self):
        low = np.where(np.isfinite(self.low), self.low, -1e3)
        high = np.where(np.isfinite(self.high), self.high, 1e3)
        return self._rng.uniform(low, high).astype(self.dtype)

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    def __repr__(self):
        return "Box(%s, %s, %s, %s)" % (self.low, self.high, self.shape, self.dtype)


def _box(spec, dtype=np.float64):
    if _GymBox is not None:
        return _GymBox(low=np.asarray(spec["low"], dtype=dtype), high=np.asarray(spec["high"], dtype=dtype),
                       dtype=dtype)
    return Box(spec["low"], spec["high"], dtype)


def config_path(name):
    """The path of a shipped config ("ddpg_landing" or "configs/ddpg_landing.toml")."""
    if os.path.exists(name):
        return name
    candidate = os.path.join(SOURCE_DIR, name if name.endswith(".toml") else "configs/%s.toml" % name)
    return candidate if os.path.exists(candidate) else name


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ValueError("override value %r: must be a bool, a number, a string or a list of them" % (value,))


def _overrides(overrides):
    """{"SECTION.KEY": value} -> ["SECTION.KEY=TOML"]"""
    if not overrides:
        return []
    if not isinstance(overrides, dict):
        raise ValueError("overrides: must be a dict of 'SECTION.KEY': value")
    return ["%s=%s" % (key, _toml_value(value)) for key, value in overrides.items()]


def _resolve(config):
    return "" if config is None else config_path(str(config))


class LanderEnv(_gym.Env if _gym is not None else object):
    """The landing task (one environment), with the Gymnasium Env API.

    config: a TOML config path or a shipped config's name (None: the built-in defaults);
    overrides: {"SECTION.KEY": value}, applied with the config file's rules.
    reset(seed=k) draws the config's training dispersions as the C++ trainer does: with
    training.dispersed_fraction > 0 that share of the episodes flies a case drawn from the
    training stream of the seed (within the [evaluation] ranges, never the evaluation's own
    cases), the others the nominal model from the config's orbit (with its start spreads).
    reset(options={"case": case}) flies a given case, for example one of evaluation_cases()
    (keep those for evaluation). info["case"] is the case flown, None for the nominal model.
    """

    metadata = {"render_modes": []}

    def __init__(self, config="ddpg_landing", overrides=None, render_mode=None):
        self._env = _titanrl.Env(_resolve(config), _overrides(overrides))
        self.observation_space = _box(self._env.observation_spec)
        self.action_space = _box(self._env.action_spec)
        self.observation_names = self._env.observation_names
        self.render_mode = render_mode
        self.config_toml = self._env.config_toml

    def reset(self, *, seed=None, options=None):
        if _gym is not None:
            super().reset(seed=seed)
        case = None
        if options:
            unknown = set(options) - {"case"}
            if unknown:
                raise ValueError("options: unknown keys %s (known: case)" % sorted(unknown))
            case = options.get("case")
        if seed is not None:
            if not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError("seed = %r: must be an integer >= 0" % (seed,))
        obs = self._env.reset(None if seed is None else int(seed), case)
        # the case flown: options["case"], a training draw (training.dispersed_fraction), or
        # None for the nominal model
        return obs, {"case": self._env.episode_case}

    def step(self, action):
        return self._env.step(np.asarray(action, dtype=np.float64).reshape(-1))

    def render(self):
        return None

    def close(self):
        pass


class VectorLanderEnv:
    """N landing environments stepped in C++ with the GIL released.

    step(actions (N, n)) -> (obs (N, m), rewards (N,), terminated (N,), truncated (N,), info);
    an environment whose episode ended is reset in the same step (Gymnasium 0.29's autoreset:
    obs holds the new episode's first observation, info["final_observation"] (N, m) the last
    observation of every environment, a finished episode's in its row). For Stable-Baselines3's
    VecEnv convention, info["terminal_observation"] is a list with, per environment, the last
    observation of an episode that ended in this step and None for the others.
    info["action_clipped"] (N,) says which actions lay outside the action space (clipped).
    reset(seed=s) seeds environment k with s + k.
    """

    def __init__(self, num_envs, config="ddpg_landing", overrides=None):
        self._envs = _titanrl.VectorEnv(int(num_envs), _resolve(config), _overrides(overrides))
        self.num_envs = int(num_envs)
        self.single_observation_space = _box(self._envs.observation_spec)
        self.single_action_space = _box(self._envs.action_spec)
        low = np.tile(self.single_observation_space.low, (self.num_envs, 1))
        high = np.tile(self.single_observation_space.high, (self.num_envs, 1))
        self.observation_space = _GymBox(low, high, dtype=np.float64) if _GymBox else Box(low, high)
        low = np.tile(self.single_action_space.low, (self.num_envs, 1))
        high = np.tile(self.single_action_space.high, (self.num_envs, 1))
        self.action_space = _GymBox(low, high, dtype=np.float64) if _GymBox else Box(low, high)

    def reset(self, *, seed=None, options=None):
        if options:
            raise ValueError("options: VectorLanderEnv.reset takes none")
        return self._envs.reset(None if seed is None else int(seed)), {}

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self._envs.step(np.asarray(actions, dtype=np.float64))
        final = info["final_observation"]
        info["terminal_observation"] = [final[k].copy() if terminated[k] or truncated[k] else None
                                        for k in range(self.num_envs)]
        return obs, rewards, terminated, truncated, info

    def close(self):
        pass


def simulate(config=None, overrides=None, controls=None, sample_interval_s=None):
    """Flies the config's simulation (constant [simulation] controls, or `controls` rows
    t_s, alpha_rad, thrust_n) as `titanrl simulate` does, recording every sample_interval_s
    seconds (None: the config's simulation.sample_interval_s). Returns {"trajectory": {column:
    array}, "summary": dict} with the summary.json fields."""
    rows = None if controls is None else np.asarray(controls, dtype=np.float64)
    interval = None if sample_interval_s is None else float(sample_interval_s)
    return _titanrl.simulate(_resolve(config), _overrides(overrides), rows, interval)


def atmosphere(table, altitudes_km, interpolation="log"):
    """Density, temperature, speed of sound and scale height of a table at altitudes_km."""
    return _titanrl.atmosphere(table, np.atleast_1d(np.asarray(altitudes_km, dtype=np.float64)), interpolation)


def load_policy(path):
    """An exported policy: call it with one observation (m,) or a batch (B, m) of float64 or
    float32; .metadata, .action_names and .observation_names describe it."""
    return _titanrl.Policy(str(path))


def evaluation_cases(config="ddpg_landing", seed=None, n=None, overrides=None, nominal=False):
    """The dispersed cases `titanrl evaluate` flies for `seed` (default: evaluation.seed), in
    its order; pass one as reset(options={"case": case})."""
    return _titanrl.evaluation_cases(_resolve(config), _overrides(overrides), seed, n, nominal)


def register():
    """Registers titanrl/Landing-v0 (configs/ddpg_landing.toml) and titanrl/LandingBook-v0
    (configs/ddpg_book.toml) with gymnasium; needs gymnasium."""
    if _gym is None:
        raise ImportError("titanrl.register() needs gymnasium (not in Debian bookworm: pip install gymnasium)")
    from gymnasium.envs.registration import register as gym_register, registry
    for env_id, config in (("titanrl/Landing-v0", "ddpg_landing"), ("titanrl/LandingBook-v0", "ddpg_book")):
        if env_id not in registry:
            gym_register(id=env_id, entry_point="titanrl:LanderEnv", kwargs={"config": config_path(config)})
