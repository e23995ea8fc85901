"""A native TorchRL environment over the Rust batch: E worlds × N drones in one ``EnvBase``.

:class:`SwarmTorchEnv` is to swarm-env what ``VmasEnv`` is to VMAS: batch size = the number
of worlds, one agent group ``"agents"`` of N drones, every world stepped by one Rust call
(the GIL released). It needs ``torchrl`` and ``tensordict`` (``pip install 'swarm-env[marl]'``;
torchrl ≥ 0.11).

**Crashed drones.** A drone that crashes is ``("agents", "terminated")`` in its crash step and
then sits out: zero observation and reward, its actions ignored, ``("agents", "mask")`` False —
while the others fly on (the ParallelEnv's rule, :class:`~swarm_env.SwarmParallelEnv`). A world's
episode ends (root ``"done"``) when every drone has crashed (``"terminated"``) or at the time
limit (``"truncated"``), and the world is reset by the next ``reset`` with a ``"_reset"`` mask,
as TorchRL's collectors and ``step_and_maybe_reset`` do: the batch has already reset it in Rust
(with the next seed of the world's own sequence), so the reset only returns its observations.
A loss masks the sat-out rows with ``("agents", "mask")`` of the *current* step (True = the
drone acted: its transition is real).

Keys (E worlds, N drones, D observation entries, A action entries, S state entries):

================================  =========  =====  =====================================================
key                               shape      dtype  meaning
================================  =========  =====  =====================================================
``("agents", "observation")``     (E, N, D)  f32    per-drone observation (the ParallelEnv's)
``("agents", "action")``          (E, N, A)  f32    normalised action in [−1, 1]
``("agents", "reward")``          (E, N, 1)  f32    per-drone reward (0 once sat out)
``("agents", "done")``            (E, N, 1)  bool   terminated or truncated in this step
``("agents", "terminated")``      (E, N, 1)  bool   crashed in this step
``("agents", "truncated")``       (E, N, 1)  bool   alive at the time limit
``("agents", "mask")``            (E, N)     bool   the drone is in the world (acts next step)
``"state"``                       (E, S)     f32    the world's global state (centralised critics)
``"done"``                        (E, 1)     bool   the world's episode ended
``"terminated"``                  (E, 1)     bool   … because every drone crashed
``"truncated"``                   (E, 1)     bool   … at the time limit
================================  =========  =====  =====================================================

**Seeding** (the evaluation protocol, :mod:`swarm_env.protocol`): ``SwarmTorchEnv(seed=s)`` or
``env.set_seed(s)`` seeds world e with ``s + e`` at the next full reset (as
:class:`~swarm_env.vector.SwarmVecEnv`; ``set_seed`` returns TorchRL's next seed, derived from
``s``); later full resets continue each world's sequence. Training runs use
seeds below :data:`~swarm_env.protocol.EVAL_SEED_BASE`.

**Zero copy.** Each step's arrays are written by Rust into fresh numpy buffers that the
returned tensors share (``torch.from_numpy``): no copy between the core and the tensordict,
and no buffer reused across steps (a stored rollout never changes under you).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm_env import _core
from swarm_env.config import ScenarioConfig, make_config
from swarm_env.parallel import _check_seed

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as e:  # pragma: no cover - exercised without the marl extra
    raise ImportError("swarm_env.integrations.torchrl needs torchrl: pip install 'swarm-env[marl]'") from e

__all__ = ["SwarmTorchEnv"]

GROUP = "agents"


class SwarmTorchEnv(EnvBase):  # type: ignore[misc]
    """E worlds of a scenario as one TorchRL env (see the module docstring for the keys).

    Args:
        scenario: a preset name (``"random"``, ``"hard"``, ``"quadrotor"``, ``"field"``, …) or a
            :class:`~swarm_env.config.ScenarioConfig`; ``overrides`` replace top-level fields.
        num_worlds: E, the batch size.
        seed: world e is seeded with ``seed + e``.
        device: where the tensors live (the simulation runs on the CPU; ``"cpu"`` is zero-copy).
    """

    batch_locked = True

    def __init__(
        self,
        scenario: str | ScenarioConfig = "random",
        num_worlds: int = 256,
        seed: int = 0,
        device: str | torch.device = "cpu",
        **overrides: Any,
    ) -> None:
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an int ≥ 1, got {num_worlds!r}")
        seed = _check_seed(seed, num_worlds)
        self.config = make_config(scenario, **overrides)
        self._batch = _core.BatchEnv(self.config.to_json(), [seed + e for e in range(num_worlds)])
        self._batch.end_rule = "all_done"
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        self.num_worlds = num_worlds
        self.n_drones = self._batch.n_drones
        # The first reset starts every world's seeded episode; later full resets continue the
        # worlds' sequences unless set_seed gave new seeds.
        self._seeds: list[int] | None = [seed + e for e in range(num_worlds)]
        self._mask = np.ones((num_worlds, self.n_drones), dtype=bool)
        self._ended: set[int] = set()
        self._last_ended: list[int] = []
        self._make_specs()

    # -- specs -------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        e, n = self.num_worlds, self.n_drones
        d, a, s = self._batch.obs_dim, self._batch.action_dim, self._batch.state_dim
        dev = self.device
        flag = Categorical(n=2, shape=(e, n, 1), dtype=torch.bool, device=dev)
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Bounded(-1.0, 1.0, (e, n, d), dtype=torch.float32, device=dev),
                        "mask": Categorical(n=2, shape=(e, n), dtype=torch.bool, device=dev),
                    },
                    shape=(e, n),
                ),
                "state": Bounded(-1.0, 1.0, (e, s), dtype=torch.float32, device=dev),
            },
            shape=(e,),
        )
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    {"action": Bounded(-1.0, 1.0, (e, n, a), dtype=torch.float32, device=dev)}, shape=(e, n)
                )
            },
            shape=(e,),
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((e, n, 1), dtype=torch.float32, device=dev)}, shape=(e, n))},
            shape=(e,),
        )
        world_flag = Categorical(n=2, shape=(e, 1), dtype=torch.bool, device=dev)
        self.done_spec = Composite(
            {
                "done": world_flag.clone(),
                "terminated": world_flag.clone(),
                "truncated": world_flag.clone(),
                GROUP: Composite(
                    {"done": flag.clone(), "terminated": flag.clone(), "truncated": flag.clone()}, shape=(e, n)
                ),
            },
            shape=(e,),
        )

    # -- EnvBase -----------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self._seeds = None
            return
        seed = _check_seed(seed, self.num_worlds)
        self._seeds = [seed + e for e in range(self.num_worlds)]

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(array)
        return t if self.device == torch.device("cpu") else t.to(self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        e, n = self.num_worlds, self.n_drones
        b = self._batch
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            b.reset(self._seeds)
            self._seeds = None
            self._mask[:] = True
            obs = b.observations().reshape(e, n, -1)
            state = b.states()
        else:
            # A partial reset: TorchRL keeps the input's values where "_reset" is False, so only
            # the reset worlds' rows are filled (the rest of the buffers is never read).
            worlds = [int(w) for w in np.flatnonzero(reset.reshape(e).cpu().numpy())]
            fresh = [w for w in worlds if w not in self._ended]
            if fresh:
                b.reset_worlds(fresh)
            self._mask[worlds] = True
            obs = np.empty((e, n, b.obs_dim), dtype=np.float32)
            state = np.empty((e, b.state_dim), dtype=np.float32)
            if worlds:
                obs[worlds] = b.observations_of(worlds)
                state[worlds] = b.states_of(worlds)
        self._ended = set()
        false_world = torch.zeros((e, 1), dtype=torch.bool, device=self.device)
        false_agent = torch.zeros((e, n, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                GROUP: TensorDict(
                    {
                        "observation": self._tensor(obs),
                        "mask": self._tensor(self._mask.copy()),
                        "done": false_agent,
                        "terminated": false_agent.clone(),
                        "truncated": false_agent.clone(),
                    },
                    batch_size=(e, n),
                    device=self.device,
                ),
                "state": self._tensor(state),
                "done": false_world,
                "terminated": false_world.clone(),
                "truncated": false_world.clone(),
            },
            batch_size=(e,),
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        e, n = self.num_worlds, self.n_drones
        b = self._batch
        action = tensordict.get((GROUP, "action"))
        acts = np.ascontiguousarray(action.detach().to("cpu", torch.float32).numpy().reshape(e * n, -1))
        obs = np.empty((e * n, b.obs_dim), dtype=np.float32)
        rew = np.empty(e * n, dtype=np.float32)
        term = np.empty(e * n, dtype=bool)
        trunc = np.empty(e * n, dtype=bool)
        ended = b.step_into(acts, obs, rew, term, trunc, final_rows=True)
        state = b.states(final_rows=True)
        term_w, trunc_w = term.reshape(e, n), trunc.reshape(e, n)
        mask = self._mask & ~term_w
        world_done = np.zeros((e, 1), dtype=bool)
        world_done[ended] = True
        world_trunc = world_done & trunc_w.any(axis=1, keepdims=True)
        # The world's state moves on: a world that ended starts afresh at the coming reset.
        self._mask = mask.copy()
        self._ended = set(ended)
        self._last_ended = list(ended)
        return TensorDict(
            {
                GROUP: TensorDict(
                    {
                        "observation": self._tensor(obs.reshape(e, n, -1)),
                        "reward": self._tensor(rew.reshape(e, n, 1)),
                        "done": self._tensor((term_w | trunc_w)[..., None]),
                        "terminated": self._tensor(term_w[..., None]),
                        "truncated": self._tensor(trunc_w[..., None]),
                        "mask": self._tensor(mask),
                    },
                    batch_size=(e, n),
                    device=self.device,
                ),
                "state": self._tensor(state),
                "done": self._tensor(world_done),
                "terminated": self._tensor(world_done & ~world_trunc),
                "truncated": self._tensor(world_trunc),
            },
            batch_size=(e,),
            device=self.device,
        )

    # -- extras ------------------------------------------------------------------------------
    def final_metrics(self, worlds: Sequence[int] | None = None) -> list[dict[str, Any]]:
        """The metrics of the episodes that ended in the last step (``worlds``: which; default
        all that ended), as :meth:`swarm_env.SwarmParallelEnv.metrics` gives them."""
        ws = self._last_ended if worlds is None else list(worlds)
        return [dict(self._batch.final_metrics(w)) for w in ws]
