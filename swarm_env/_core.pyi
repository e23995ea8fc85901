"""Type stubs of the native module ``swarm_env._core`` (Rust, PyO3)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

def validate_config(config_json: str) -> None:
    """Raises ``ValueError`` naming the first invalid field (dotted path)."""

def preset_config_json(name: str, n_groups: int | None = None) -> str:
    """The ``"paper"``, ``"random"``, ``"hard"``, ``"quadrotor"``, ``"field"`` or ``"large"`` preset as JSON;
    ``n_groups`` sizes the ``large`` grid of diamonds (default 300 = 1,200 drones)."""

def quadrotor_preset_json(name: str) -> str:
    """A quadrotor parameter preset (``"px4_sih_quadx"``, ``"crazyflie"``) as JSON."""

def quadrotor_rollout(
    params_json: str, dt: float, state0: npt.NDArray[np.float64], rotor_speed_commands: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """One quadrotor's rigid body alone: from ``state0`` (p, v, q = (w, x, y, z), ω, η; 17
    values), one RK4 step of ``dt`` s per row of ``rotor_speed_commands`` (K, 4) rad/s, each
    held over its step. Returns the states (K + 1, 17)."""

class CoreEnv:
    """One world of N drones; see ``swarm_env.SwarmParallelEnv`` for the semantics."""

    def __init__(self, config_json: str, seed: int = 0) -> None: ...
    @property
    def n_drones(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def action_dim(self) -> int:
        """Entries of one drone's action (3, or 4 at the quadrotor's other action levels)."""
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
    @property
    def pair_search(self) -> str:
        """``"grid"`` (default, O(N) per step) or ``"all_pairs"`` (the O(N²) reference; same results)."""
    def set_pair_search(self, v: str) -> None:
        """Selects ``"grid"`` or ``"all_pairs"``; any other value raises ValueError."""
    def config_json(self) -> str: ...
    def reset(self, seed: int | None = None) -> npt.NDArray[np.float32]:
        """Starts an episode; returns observations of shape (N, D)."""
    def step(
        self, actions: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], list[float], list[bool], list[bool], list[bool], bytes]:
        """actions (N, 3) float32 → (obs (N, D), rewards, terminated, truncated, acting, causes);
        ``causes`` holds one code per drone (0 none, 1 obstacle, 2 drone, 3 out of bounds,
        4 ground): PyO3 turns the Rust ``Vec<u8>`` into ``bytes``, indexable as ints."""
    def observations(self) -> npt.NDArray[np.float32]: ...
    def alive(self) -> list[bool]: ...
    def state(self) -> npt.NDArray[np.float32]: ...
    def metrics(self) -> dict[str, Any]:
        """The episode's metrics so far (SPEC §5): int counts, float figures (``inf`` for a
        minimum distance with nothing to measure), ``None`` for absent figures, lists
        (``avoidance_periods_s``), bools (``avoidance_unfinished``)."""
    def drone_states(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(positions, velocities, nominal slots), each (N, 3)."""
    def obstacle_states(
        self,
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(true positions (M, 3), then the estimates' positions, velocities and horizon
        predictions, each (T, 3)): T = M filters in obstacle order with ``position`` sensing, the
        T confirmed tracks with ``range_bearing``."""
    def tracks(self) -> dict[str, Any]:
        """The confirmed tracks (``range_bearing``; empty with ``position``): ``id`` (T,) int64,
        ``position`` and ``velocity`` (T, 3), ``covariance`` (T, 6, 6), ``hit`` (list of T bools:
        updated this step); rows aligned with :meth:`obstacle_states`' estimates."""
    def scan(self) -> dict[str, Any]:
        """This step's detections (``range_bearing``; empty with ``position``), in the order the
        tracker took them: ``z`` (K, 3) world position, m; ``covariance`` (K, 3, 3), m²; ``rbe``
        (K, 3) range m, azimuth and elevation rad; ``drone`` (K,) int64; ``source`` (K,) int64,
        the obstacle measured or −1 for clutter (ground truth the tracker never reads)."""
    def render(self, width: int = 800, height: int = 400) -> npt.NDArray[np.uint8]:
        """An RGB frame (height, width, 3)."""
    def __getnewargs__(self) -> tuple[str, int]: ...
    def __getstate__(self) -> bytes: ...
    def __setstate__(self, state: bytes) -> None: ...

def validate_expert_config(config_json: str) -> None:
    """Raises ``ValueError`` naming the first invalid expert field (``expert.<field>``)."""

def expert_preset_json(name: str) -> str:
    """The ``"paper"``, ``"adaptive"`` or ``"adaptive_legacy"`` expert preset as JSON."""

def evaluate_expert(scenario_json: str, expert_json: str, seeds: list[int]) -> list[dict[str, Any]]:
    """One closed-loop expert episode per seed (GIL released, parallel); metrics in seed order."""

def bench_mpc_backends(scenario_json: str, expert_json: str, seeds: list[int], repeats: int = 3) -> str:
    """Times the ``fast`` and ``clarabel`` MPC backends on the MPC problems of one closed-loop
    episode per seed; a JSON list with one object per backend (``backend``, ``solves``,
    ``mean_us``, ``median_us``, ``p95_us``, ``unconstrained_share``, ``mean_iterations``,
    ``failed``). Raises ``ValueError`` for bad configs, ``repeats`` outside 1..=1000 or an
    empty seed list."""

def record_mpc_problems(scenario_json: str, expert_json: str, seeds: list[int]) -> dict[str, Any]:
    """The MPC problems of one closed-loop episode per seed with both backends' solutions:
    ``params`` (dict: ``ts``, ``horizon``, ``q_pos``, ``q_vel``, ``r``, ``max_acc``,
    ``max_acc_z``), ``drone`` (n,) uint64, ``x0`` (n, 6), ``x_ref`` (n, N, 6), ``u_fast`` and
    ``u_clarabel`` (n, N, 3) float64 (m/s²; zeros where a solve failed). Raises ``ValueError``
    for bad configs or a seed list outside 1..=1000 entries."""

class Expert:
    """The hybrid PSO-MPC expert (or an ablation) for the scenario of a ``CoreEnv``."""

    def __init__(self, config_json: str, env: CoreEnv) -> None: ...
    def config_json(self) -> str: ...
    def act(self, env: CoreEnv) -> npt.NDArray[np.float32]:
        """Normalised actions (N, 3) for the env's current state; advances once per env step."""
    def run_episode(self, env: CoreEnv, record: bool = False) -> dict[str, npt.NDArray[Any]] | None:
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
    def action_dim(self) -> int: ...
    @property
    def rows(self) -> int: ...
    def set_parallel(self, on: bool) -> None: ...
    @property
    def end_rule(self) -> str:
        """``"first_crash"`` (default) or ``"all_done"`` (crashed drones sit out until every drone is done)."""
    @end_rule.setter
    def end_rule(self, rule: str) -> None: ...
    def reset(self, seeds: list[int] | None = None) -> npt.NDArray[np.float32]: ...
    def reset_worlds(self, worlds: list[int]) -> npt.NDArray[np.float32]:
        """Resets the listed worlds (each continues its seed sequence); every world's observations."""
    def observations(self) -> npt.NDArray[np.float32]: ...
    def observations_of(self, worlds: list[int]) -> npt.NDArray[np.float32]:
        """The current observations (len(worlds), N, D) of the listed worlds."""
    def states_of(self, worlds: list[int]) -> npt.NDArray[np.float32]:
        """The current global states (len(worlds), S) of the listed worlds."""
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
        final_rows: bool = False,
    ) -> list[int]:
        """Like ``step`` but writes into caller-owned C-contiguous buffers; with ``final_rows`` the
        rows of an ended world hold its episode's final observations."""
    def final_observations(self, e: int) -> npt.NDArray[np.float32]: ...
    @property
    def state_dim(self) -> int: ...
    def states(self, final_rows: bool = False) -> npt.NDArray[np.float32]:
        """Every world's global state (E, S), the centralised critic's input (``final_rows``: the
        final state of a world that ended in the last step)."""
    def final_state(self, e: int) -> npt.NDArray[np.float32]:
        """World e's global state (S,) at the end of the episode that ended in the last step."""
    def episode_end(self, e: int) -> dict[str, float]: ...
    def final_metrics(self, e: int) -> dict[str, Any]: ...
    def final_causes(self, e: int) -> bytes:
        """World e's cause code per drone (as ``CoreEnv.step``'s ``causes``) in its last step."""
    def world_metrics(self, e: int) -> dict[str, Any]: ...
    def render(self, e: int = 0, width: int = 800, height: int = 400) -> npt.NDArray[np.uint8]: ...

class BatchExpert:
    """One expert per world of a ``BatchEnv`` (parallel over worlds)."""

    def __init__(self, config_json: str, batch: BatchEnv) -> None: ...
    def act(self, batch: BatchEnv) -> npt.NDArray[np.float32]:
        """Normalised expert actions (rows, 3)."""

def validate_shield_config(config_json: str) -> None:
    """Raises ``ValueError`` naming the first invalid shield field (``shield.<field>``)."""

def shield_default_config_json() -> str:
    """The default shield configuration as JSON."""

class Shield:
    """The safety shield (``swarm_core::control::shield``) for the drones of a ``CoreEnv``."""

    def __init__(self, config_json: str, env: CoreEnv) -> None: ...
    def config_json(self) -> str: ...
    def filter(
        self, env: CoreEnv, actions: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """actions (N, 3) float32 → (filtered (N, 3) float32, intervened (N,), infeasible (N,))."""
    def stats(self) -> dict[str, float]:
        """decisions, interventions, infeasible, solves, solver_failures, constraints, intervention_rate."""
    def reset_stats(self) -> None: ...

class BatchShield:
    """One shield per world of a ``BatchEnv`` (parallel over worlds)."""

    def __init__(self, config_json: str, batch: BatchEnv) -> None: ...
    def config_json(self) -> str: ...
    def set_parallel(self, on: bool) -> None: ...
    def filter(
        self, batch: BatchEnv, actions: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """actions (rows, 3) float32 → (filtered (rows, 3) float32, intervened (rows,), infeasible (rows,))."""
    def stats(self) -> dict[str, float]: ...
    def reset_stats(self) -> None: ...
