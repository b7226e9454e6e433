"""Small gymnasium environments with a known answer, for tests and documentation.

:class:`LavaCorridor` is the probe environment of the LRPG tests: a winding, one-cell-wide
corridor with lava on every side. Its optimal policy is unique on the visited states (one right
move per cell) and *sensitive to observation noise*: a policy that reads the wrong cell takes
the wrong move and falls into the lava. Among the optimal policies, some keep their action
under bounded noise (when the noise cannot make one cell look like another) and some do not,
which is exactly the freedom LRPG uses (Section 4): vanilla training only sees clean
observations and has no reason to prefer the robust ones.

:class:`SignMatch` is the opposite case, built so that robustness *costs* return: the right action
is the sign of the observation, and noise much larger than the signal makes the most robust
policy (a constant one) lose half the return. It is the probe of the lexicographic constraint:
a strong robust term must be held back by lambda so that the return stays within the tolerance.

>>> env = LavaCorridor(path="RD")
>>> obs, _ = env.reset(seed=0)
>>> obs.tolist()
[1.0, 0.0, 0.0]
>>> obs, reward, terminated, truncated, _ = env.step(LavaCorridor.RIGHT)
>>> obs.tolist(), reward, terminated
([0.0, 1.0, 0.0], 0.5, False)
>>> env.step(LavaCorridor.UP)[1:3]  # the corridor turns down here: up is lava
(0.0, True)
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

_MOVES: dict[str, tuple[int, int]] = {"U": (0, -1), "R": (1, 0), "D": (0, 1)}


class LavaCorridor(gym.Env[np.ndarray, np.int64]):
    """A winding corridor beside lava; the observation is the agent's position.

    The corridor is the sequence of cells visited by the moves in ``path`` (``"U"``, ``"R"``,
    ``"D"``) from the start cell; every other cell is lava. At corridor cell ``i`` the agent must
    play ``path[i]``: it then moves on and receives ``1 / len(path)`` (so an episode that reaches
    the goal, the cell after the last move, returns exactly 1); any other action steps into the
    lava and ends the episode with reward 0. Episodes last at most ``len(path)`` steps.

    :param path: the moves of the corridor, a non-empty string over ``"URD"``; consecutive
        ``"U"`` and ``"D"`` (going back) are rejected. Default: 8 moves with four turns.
    :param observation: ``"onehot"`` (default): the position as a float32 one-hot vector over the
        ``len(path) + 1`` corridor cells, like MiniGrid's symbolic image in miniature (additive
        noise changes every entry); ``"xy"``: the cell's integer grid coordinates ``(x, y)`` as
        float32.
    :param render_mode: ``None`` or ``"ansi"`` (a text picture of the grid).
    """

    UP, RIGHT, DOWN = 0, 1, 2
    metadata = {"render_modes": ["ansi"]}

    def __init__(
        self,
        path: str = "RRDDRRUU",
        observation: Literal["onehot", "xy"] = "onehot",
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(path, str) or not path or set(path) - set(_MOVES):
            raise ValueError(f"path must be a non-empty string over 'URD', got {path!r}")
        if "UD" in path or "DU" in path:
            raise ValueError(f"path must not go back on itself ('UD' or 'DU'), got {path!r}")
        if observation not in ("onehot", "xy"):
            raise ValueError(f"observation must be 'onehot' or 'xy', got {observation!r}")
        if render_mode not in (None, "ansi"):
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.path = path
        self.observation = observation
        self.render_mode = render_mode
        self.correct_actions = np.array(["URD".index(move) for move in path], dtype=np.int64)
        cells = [(0, 0)]
        for move in path:
            dx, dy = _MOVES[move]
            cells.append((cells[-1][0] + dx, cells[-1][1] + dy))
        ys = [y for _, y in cells]
        self.cells = np.array([(x, y - min(ys)) for x, y in cells], dtype=np.float32)
        self.n_cells = len(cells)
        self.action_space = spaces.Discrete(3)
        if observation == "onehot":
            self.observation_space = spaces.Box(0.0, 1.0, (self.n_cells,), np.float32)
        else:
            high = self.cells.max(axis=0)
            self.observation_space = spaces.Box(np.zeros(2, np.float32), high, (2,), np.float32)
        self._index = 0
        self._in_lava = False

    def _obs(self) -> np.ndarray:
        if self.observation == "onehot":
            obs = np.zeros(self.n_cells, dtype=np.float32)
            obs[self._index] = 1.0
            return obs
        return self.cells[self._index].copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start at the first cell (the environment is deterministic; ``seed`` seeds ``np_random``)."""
        super().reset(seed=seed)
        self._index = 0
        self._in_lava = False
        return self._obs(), {"cell": 0}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Play ``path[i]`` to advance (reward ``1/len(path)``); anything else is lava (reward 0)."""
        if self._in_lava or self._index >= len(self.path):
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (up), 1 (right) or 2 (down), got {action!r}")
        if int(action) != self.correct_actions[self._index]:
            self._in_lava = True
            return self._obs(), 0.0, True, False, {"cell": self._index, "lava": True}
        self._index += 1
        terminated = self._index == len(self.path)
        return (
            self._obs(),
            1.0 / len(self.path),
            terminated,
            False,
            {"cell": self._index, "lava": False},
        )

    def render(self) -> str | None:
        """Text picture: ``A`` agent, ``G`` goal, ``.`` corridor, ``~`` lava (``X`` agent in lava)."""
        if self.render_mode != "ansi":
            return None
        width, height = (self.cells.max(axis=0) + 1).astype(int)
        grid = [["~"] * width for _ in range(height)]
        for x, y in self.cells.astype(int):
            grid[y][x] = "."
        gx, gy = self.cells[-1].astype(int)
        grid[gy][gx] = "G"
        ax, ay = self.cells[self._index].astype(int)
        grid[ay][ax] = "X" if self._in_lava else "A"
        return "\n".join("".join(row) for row in grid)


class SignMatch(gym.Env[np.ndarray, Any]):
    """Guess the sign: the observation is ``+1`` or ``-1``, action 1 (resp. 0) earns reward 1.

    Each step draws a new sign uniformly; an episode lasts ``length`` steps, so the optimal
    return is ``J* = length`` and any constant policy gets ``length / 2`` in expectation. Under
    uniform observation noise of bound ``b > 1`` the sign survives with probability
    ``(b + 1) / (2b)`` only, so a policy invariant to the noise (small K_T) must ignore the
    observation and lose return: the utility-robustness trade-off in its simplest form.

    With ``continuous=True`` the action is a number ``a`` in ``[-1, 1]`` and the reward
    ``(1 + a * sign) / 2``: the same optimum (``a = sign``, ``J* = length``) and the same value of
    every constant action (``length / 2``), for SAC and Gaussian PPO.

    >>> env = SignMatch(length=3)
    >>> obs, _ = env.reset(seed=0)
    >>> reward = env.step(int(obs[0] > 0))[1]
    >>> reward
    1.0
    >>> env = SignMatch(length=3, continuous=True)
    >>> obs, _ = env.reset(seed=0)
    >>> env.step(np.array([0.0], dtype=np.float32))[1]  # a constant action earns 1/2
    0.5

    :param length: steps per episode (>= 1).
    :param continuous: a ``Box(-1, 1, (1,))`` action instead of ``Discrete(2)``.
    """

    def __init__(self, length: int = 10, continuous: bool = False) -> None:
        if not isinstance(length, int) or isinstance(length, bool) or length < 1:
            raise ValueError(f"length must be an integer >= 1, got {length!r}")
        self.length = length
        self.continuous = bool(continuous)
        self.action_space: spaces.Space = (
            spaces.Box(-1.0, 1.0, (1,), np.float32) if continuous else spaces.Discrete(2)
        )
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._sign = 1.0
        self._t = 0

    def _draw(self) -> np.ndarray:
        self._sign = 1.0 if self.np_random.random() < 0.5 else -1.0
        return np.array([self._sign], dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start an episode with a fresh sign (seeded through ``np_random``)."""
        super().reset(seed=seed)
        self._t = 0
        return self._draw(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Reward 1 for the right sign (discrete), ``(1 + a * sign) / 2`` (continuous)."""
        if self._t >= self.length:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if self.continuous:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
            if a.shape != (1,) or not np.isfinite(a[0]) or abs(a[0]) > 1.0 + 1e-6:
                raise ValueError(f"action must be one number in [-1, 1], got {action!r}")
            reward = float((1.0 + a[0] * self._sign) / 2.0)
        else:
            if not self.action_space.contains(action):
                raise ValueError(f"action must be 0 or 1, got {action!r}")
            reward = 1.0 if int(action) == int(self._sign > 0) else 0.0
        self._t += 1
        return self._draw(), reward, False, self._t >= self.length, {}


if "lrpg/LavaCorridor-v0" not in gym.registry:
    gym.register(id="lrpg/LavaCorridor-v0", entry_point="lrpg.toy_envs:LavaCorridor")
if "lrpg/SignMatch-v0" not in gym.registry:
    gym.register(id="lrpg/SignMatch-v0", entry_point="lrpg.toy_envs:SignMatch")
