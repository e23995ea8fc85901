"""Trained stable-baselines3 models as swarm-env policies (``--policy sb3:PATH.zip``).

Models saved by the scripts in ``baselines/`` carry a sidecar ``PATH.swarm.json`` saying which
algorithm trained them and in which mode: ``"shared"`` (one policy per drone on the
per-drone observation, as over :class:`swarm_env.vector.SwarmVecEnv`) or ``"central"`` (one
policy for the whole swarm on the Gymnasium env's flat observation). Shared models may
also have trained on extended rows (``"obs"``: ``"local+state"`` for a centralised critic,
``"local+expert"`` for a residual on top of an expert, ``"residual"`` then names the expert
and the scale), and name the seeds that keyed their training worlds
(``"train_world_seeds"``, see :mod:`swarm_env.protocol`).

Inference of PPO/A2C MLP policies runs through :class:`NumpyActor` (the same deterministic
action as SB3's ``predict``, without torch's per-call overhead); other models use ``predict``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm_env.integrations.policy_runner import Decide, EpisodeRunner, Layers, numpy_forward, numpy_layers

if TYPE_CHECKING:
    from swarm_env.expert import ExpertConfig


def residual_expert_config(residual: dict[str, Any]) -> ExpertConfig:
    """The :class:`~swarm_env.expert.ExpertConfig` a residual model was trained on top of: the
    sidecar's ``"expert_config"`` when it pins one; otherwise the named policy with the adaptive
    variant's robustness mechanisms off (:meth:`~swarm_env.expert.ExpertConfig.adaptive_legacy`).
    A field the pinned config lacks takes its "off" value (``ISSUE8_OFF``), not the current
    default, so the model always flies over the expert it was trained with."""
    from swarm_env.expert import EXPERT_POLICIES, ISSUE8_OFF, ExpertConfig, PsoConfig

    fields = residual.get("expert_config")
    if fields is not None:
        return ExpertConfig(**{**ISSUE8_OFF, **fields, "pso": PsoConfig(**fields["pso"])})
    name = residual["expert"]
    if name not in EXPERT_POLICIES:
        raise ValueError(f"residual.expert must be one of {sorted(EXPERT_POLICIES)}, got {name!r}")
    return ExpertConfig.adaptive_legacy(**EXPERT_POLICIES[name])


def sidecar_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_name(p.name.removesuffix(".zip") + ".swarm.json")


def write_sidecar(model_path: str | Path, algo: str, mode: str, **extra: Any) -> Path:
    path = sidecar_path(model_path)
    path.write_text(json.dumps({"algo": algo, "mode": mode, **extra}, indent=2, default=lambda o: None))
    return path


def read_sidecar(model_path: str | Path) -> dict[str, Any]:
    """The sidecar of a model (defaults for a model saved without one)."""
    meta: dict[str, Any] = {"algo": "PPO", "mode": "shared", "obs": "local"}
    sp = sidecar_path(model_path)
    if sp.exists():
        meta.update(json.loads(sp.read_text()))
    return meta


def load_model(model_path: str | Path) -> tuple[Any, dict[str, Any]]:
    """(model, sidecar) for a saved SB3 model."""
    import stable_baselines3 as sb3

    path = Path(model_path)
    if not path.exists():
        raise FileNotFoundError(f"no SB3 model at {path}")
    meta = read_sidecar(path)
    algo = getattr(sb3, meta["algo"], None)
    if algo is None:
        raise ValueError(f"unknown SB3 algorithm {meta['algo']!r} in {sidecar_path(path)}")
    return algo.load(path, device="cpu"), meta


class NumpyActor:
    """The deterministic action of an SB3 ``ActorCriticPolicy`` MLP (PPO/A2C ``MlpPolicy``
    or :class:`swarm_env.integrations.sb3_mappo.CentralCriticPolicy`) evaluated with numpy: the Gaussian's
    mean, clipped to the action space — what ``model.predict(obs, deterministic=True)``
    returns, at a fraction of its per-call cost. Raises ``TypeError`` for other policies."""

    def __init__(self, policy: Any) -> None:
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.torch_layers import FlattenExtractor

        if not isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution):
            raise TypeError("NumpyActor needs a diagonal-Gaussian actor-critic policy")
        if not isinstance(policy.pi_features_extractor, FlattenExtractor) or getattr(policy, "squash_output", False):
            raise TypeError("NumpyActor needs the flatten features extractor and no output squashing")
        self.in_dim = getattr(policy.mlp_extractor, "local_dim", None)
        self.layers: Layers = numpy_layers([*policy.mlp_extractor.policy_net, policy.action_net], "NumpyActor")
        self.low = policy.action_space.low
        self.high = policy.action_space.high

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if self.in_dim is not None:
            x = x[..., : self.in_dim]
        x = numpy_forward(self.layers, x)
        out: np.ndarray = np.clip(x, self.low, self.high)
        return out


class SB3Policy(EpisodeRunner):
    """Callable episode runner for :func:`swarm_env.evaluate.evaluate` (``episode_fn``).

    Flies one ParallelEnv episode: a crash ends that drone, the others fly on (as the expert
    is evaluated). ``shield`` (a :class:`swarm_env.shield.SafetyShield`) filters the actions
    when given; the metrics then carry the shield's intervention counts. ``obstacle_slots``:
    see :class:`swarm_env.integrations.policy_runner.EpisodeRunner`."""

    def __init__(self, model_path: str | Path, shield: Any = None, obstacle_slots: str | None = None) -> None:
        self.model, self.meta = load_model(model_path)
        if not sidecar_path(model_path).exists():
            self.missing_sidecar = str(sidecar_path(model_path))
        self.obstacle_slots = obstacle_slots
        self.mode = self.meta["mode"]
        if self.mode not in ("shared", "central"):
            raise ValueError(f"unknown policy mode {self.mode!r}")
        self.obs_mode = self.meta.get("obs", "local")
        if self.obs_mode not in ("local", "local+state", "local+expert"):
            raise ValueError(f"unknown observation mode {self.obs_mode!r} in {sidecar_path(model_path)}")
        self.residual: dict[str, Any] | None = self.meta.get("residual")
        #: The model reads each drone's last ``frame_stack`` observations (SB3's ``VecFrameStack``).
        self.frame_stack = int(self.meta.get("observation", {}).get("frame_stack", 1))
        if self.frame_stack < 1 or (self.frame_stack > 1 and (self.obs_mode != "local" or self.mode != "shared")):
            raise ValueError(
                f"observation.frame_stack = {self.frame_stack} in {sidecar_path(model_path)}: needs ≥ 1, and a shared "
                "policy on the drone's own observation when > 1"
            )
        self.shield = shield
        try:
            self.actor: NumpyActor | None = NumpyActor(self.model.policy)
        except (TypeError, AttributeError):
            self.actor = None

    def model_sizes(self) -> tuple[int | None, int | None]:
        """The policy network's observation and action sizes per drone (shared models; a
        central model's are the swarm's, not known per drone here)."""
        if self.mode != "shared":
            return None, None
        obs = self.model.observation_space.shape
        act = self.model.action_space.shape
        local = int(obs[0]) // self.frame_stack if self.obs_mode == "local" and len(obs) == 1 else None
        return local, int(act[0]) if len(act) == 1 else None

    def _act(self, obs: np.ndarray) -> np.ndarray:
        if self.actor is not None:
            return self.actor(obs)
        act, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(act, np.float32)

    def start(self, core: Any) -> Decide:
        """The decision function for one episode: the observation the model was trained on
        (local, + the env's state, or + the expert's action; the last ``frame_stack`` of them)
        and, for a residual policy, the expert's action plus the bounded correction."""
        from swarm_env import _core

        n = core.n_drones
        expert = None
        if self.residual is not None:
            expert = _core.Expert(residual_expert_config(self.residual).to_json(), core)
        history: np.ndarray | None = None  # the last frame_stack observations per drone, oldest first

        def decide(obs: np.ndarray) -> np.ndarray:
            nonlocal history
            if self.mode != "shared":
                a, _ = self.model.predict(obs.reshape(-1), deterministic=True)
                return np.asarray(a).reshape(n, 3)
            base = None
            if self.obs_mode == "local+state":
                obs = np.concatenate([obs, np.repeat(core.state()[None, :], n, axis=0)], axis=1)
            elif self.obs_mode == "local+expert":
                assert expert is not None
                base = expert.act(core)
                obs = np.concatenate([obs, base], axis=1)
            if self.frame_stack > 1:
                d = obs.shape[1]
                if history is None:  # as VecFrameStack: zeros before the episode's first observation
                    history = np.zeros((obs.shape[0], self.frame_stack * d), np.float32)
                history = np.roll(history, -d, axis=1)
                history[:, -d:] = obs
                obs = history
            act = self._act(obs)
            if base is not None and self.residual is not None:
                act = np.clip(base + float(self.residual["scale"]) * act, -1.0, 1.0)
            return act

        return decide
