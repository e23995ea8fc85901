"""Type stubs of the native module ``swarm_env._core`` (Rust, PyO3)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

def validate_config(config_json: str) -> None:
    """Raises ``ValueError`` naming the first invalid field (dotted path)."""

def preset_config_json(name: str) -> str:
    """The ``"paper"`` or ``"random"`` preset as JSON."""

class CoreEnv:
    """One world of N drones; see ``swarm_env.SwarmParallelEnv`` for the semantics."""

    def __init__(self, config_json: str, seed: int = 0) -> None: ...
    @property
    def n_drones(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def state_dim(self) -> int: ...
    @property
    def step_index(self) -> int: ...
    @property
    def done(self) -> bool: ...
    @property
    def started(self) -> bool: ...
    @property
    def episode_seed(self) -> int: ...
    def config_json(self) -> str: ...
    def reset(self, seed: int | None = None) -> npt.NDArray[np.float32]:
        """Starts an episode; returns observations of shape (N, D)."""
    def step(
        self, actions: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], list[float], list[bool], list[bool], list[bool], list[int]]:
        """actions (N, 3) float32 → (obs (N, D), rewards, terminated, truncated, acting, causes)."""
    def observations(self) -> npt.NDArray[np.float32]: ...
    def alive(self) -> list[bool]: ...
    def state(self) -> npt.NDArray[np.float32]: ...
    def metrics(self) -> dict[str, float]: ...
    def drone_states(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(positions, velocities, nominal slots), each (N, 3)."""
    def obstacle_states(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(true positions, estimated positions, estimated velocities, horizon predictions), each (M, 3)."""
    def render(self, width: int = 800, height: int = 400) -> npt.NDArray[np.uint8]:
        """An RGB frame (height, width, 3)."""
    def __getnewargs__(self) -> tuple[str, int]: ...
    def __getstate__(self) -> bytes: ...
    def __setstate__(self, state: bytes) -> None: ...

def validate_expert_config(config_json: str) -> None:
    """Raises ``ValueError`` naming the first invalid expert field (``expert.<field>``)."""

def expert_preset_json(name: str) -> str:
    """The ``"paper"`` or ``"adaptive"`` expert preset as JSON."""

def evaluate_expert(scenario_json: str, expert_json: str, seeds: list[int]) -> list[dict[str, object]]:
    """One closed-loop expert episode per seed (GIL released, parallel); metrics in seed order."""

class Expert:
    """The hybrid PSO-MPC expert (or an ablation) for the scenario of a ``CoreEnv``."""

    def __init__(self, config_json: str, env: CoreEnv) -> None: ...
    def config_json(self) -> str: ...
    def act(self, env: CoreEnv) -> npt.NDArray[np.float32]:
        """Normalised actions (N, 3) for the env's current state; advances once per env step."""
    def run_episode(self, env: CoreEnv, record: bool = False) -> dict[str, np.ndarray] | None:
        """Runs the env's episode to its end in Rust; with ``record`` the per-step trace."""
    def _force_mpc_failure(self, on: bool) -> None: ...

class BatchEnv:
    """E worlds stepped in one call with auto-reset; row e·N + i is drone i of world e."""

    def __init__(self, config_json: str, seeds: list[int]) -> None: ...
    @property
    def num_worlds(self) -> int: ...
    @property
    def n_drones(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def rows(self) -> int: ...
    def set_parallel(self, on: bool) -> None: ...
    def reset(self, seeds: list[int] | None = None) -> npt.NDArray[np.float32]: ...
    def observations(self) -> npt.NDArray[np.float32]: ...
    def step(
        self, actions: npt.NDArray[np.float32]
    ) -> tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.bool_], npt.NDArray[np.bool_], list[int]
    ]:
        """actions (rows, 3) → (obs, rewards, terminated, truncated, worlds that ended and were reset)."""
    def step_into(
        self,
        actions: npt.NDArray[np.float32],
        obs: npt.NDArray[np.float32],
        rewards: npt.NDArray[np.float32],
        terminated: npt.NDArray[np.bool_],
        truncated: npt.NDArray[np.bool_],
    ) -> list[int]:
        """Like ``step`` but writes into caller-owned C-contiguous buffers."""
    def final_observations(self, e: int) -> npt.NDArray[np.float32]: ...
    def episode_end(self, e: int) -> dict[str, float]: ...
    def final_metrics(self, e: int) -> dict[str, Any]: ...
    def final_causes(self, e: int) -> list[int]: ...
    def world_metrics(self, e: int) -> dict[str, object]: ...
    def render(self, e: int = 0, width: int = 800, height: int = 400) -> npt.NDArray[np.uint8]: ...

class BatchExpert:
    """One expert per world of a ``BatchEnv`` (parallel over worlds)."""

    def __init__(self, config_json: str, batch: BatchEnv) -> None: ...
    def act(self, batch: BatchEnv) -> npt.NDArray[np.float32]:
        """Normalised expert actions (rows, 3)."""
