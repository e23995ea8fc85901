"""Type stubs of the native module ``swarm_env._core`` (Rust, PyO3)."""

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
