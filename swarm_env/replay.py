"""3-D replays of episodes: Rerun recordings (``.rrd``) of the swarm, the obstacles and the
controller's view of them, step by step.

``swarm-env demo --record`` and ``swarm-env evaluate --record DIR`` write them; open one with
``rerun FILE.rrd`` (the viewer comes with ``pip install 'swarm-env[replay]'``). From Python:

* :func:`record_expert_episode` flies one expert episode with its trace on and writes it;
* :func:`write_recording` writes any trace (the expert's, from
  :func:`swarm_env.expert.run_expert_episode` with ``record=True``, or an :class:`EnvRecorder`'s);
* :class:`EnvRecorder` records the same arrays from the env itself, step by step, for a policy
  that is not the expert (:func:`swarm_env.evaluate.evaluate` uses it for ``random``,
  ``sb3:`` and ``rllib:`` policies, through :class:`RecordingRunner` for the learned ones).

**Frames and units.** Every position is in the world frame (x forward, y left, z up), in
metres; the 3-D view's coordinates are declared Forward-Left-Up. Two timelines index the data:
``step``, the env's step index k, and ``sim_time``, the simulated time k·Ts in seconds. Frame k
shows the state at step k, when the policy decided (before the env's step k → k + 1): an
episode of T steps has T frames, k = 0 … T − 1. A crash in the step k → k + 1 is an event at
step k + 1.

**Entity paths** (instance i of a per-drone entity is drone i; drones are grouped by subgroup
through class ids, subgroup g of N/G consecutive drones, its class named ``front``,
``middle``, ``rear``, then ``group g``, with :data:`CRASHED_CLASS` for crashed drones):

====================================  ======================================================
``world/drones``                      ``Points3D``: the drones, coloured by subgroup (crashed:
                                      grey), radius half the drone collision distance
``world/formation/slots``             ``Points3D``: the nominal formation slots
``world/formation/targets``           ``Points3D`` (expert): each slot shifted by its
                                      subgroup's commanded shift Δc (the PSO's plan, as the
                                      reference reaches it at the MPC horizon's end)
``world/mpc_plans``                   ``LineStrips3D`` (expert): each drone's MPC plan
                                      x(0) … x(N_h) (empty: crashed, failed solve, no MPC)
``world/obstacles``                   ``Ellipsoids3D``: the true obstacles, spheres of the
                                      safety radius r (a drone closer than r has collided)
``world/estimates``                   ``Ellipsoids3D``: each obstacle's estimate (its filter,
                                      or with ``range_bearing`` sensing the nearest confirmed
                                      track) with its 1σ ellipsoid (position covariance)
``world/predictions``                 ``LineStrips3D``: each estimate's predicted path over
                                      the prediction horizon
``events``                            ``TextLog``: trigger onsets, PSO runs, return start and
                                      end, crashes
``metrics/min_obstacle_distance_m``   ``Scalars``: min over live drones and obstacles of the
                                      true 3-D distance, m
``metrics/formation_rms_m``           ``Scalars``: RMS over live drones of the distance to
                                      the slot, m
``metrics/safety_radius_m``           ``Scalars``: r, for reference
``status/phase``                      ``Scalars`` (expert): 0 cruise, 1 avoiding, 2 returning
``status/pso_runs``                   ``Scalars`` (expert): PSO runs so far
``status/crashed_drones``             ``Scalars``: drones lost so far
``episode``                           ``TextDocument`` (static): policy, scenario, seed and
                                      the episode's metrics
====================================  ======================================================
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from swarm_env.config import ScenarioConfig, make_config
from swarm_env.integrations.policy_runner import Decide, EpisodeRunner
from swarm_env.plots import GROUP_NAMES

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

    from swarm_env import _core

Trace = Mapping[str, npt.NDArray[Any]]
"""An episode's per-step arrays by name (:func:`swarm_env.expert.run_expert_episode`'s trace
or :meth:`EnvRecorder.trace`); see :func:`write_recording` for the keys it reads."""

#: The subgroups' colours (RGB; matplotlib's tab colours, as :data:`swarm_env.plots.GROUP_COLORS`).
# The recordings' application id (a blueprint applies to the recordings of its id).
APPLICATION_ID = "swarm-env"
GROUP_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75), (188, 189, 34))
#: The class id of crashed drones (``world/drones``; subgroup g has class id g).
CRASHED_CLASS = 65535
CRASHED_RGB = (110, 110, 110)
OBSTACLE_RGB = (214, 39, 40)
ESTIMATE_RGB = (255, 165, 0)
PREDICTION_RGB = (255, 200, 60)
SLOT_RGB = (150, 150, 150)

#: The env's cause codes (``CoreEnv.step``): what ended a drone in a step.
CAUSE_TEXT = {1: "obstacle collision", 2: "drone collision", 3: "out of bounds", 4: "hit the ground"}
#: Cause code of a crash :class:`EnvRecorder` cannot attribute (drones lost to different causes
#: in the same step).
CAUSE_UNATTRIBUTED = 255
PHASES = ("cruise", "avoiding", "returning")

REPLAY_EXTRA_HINT = "pip install 'swarm-env[replay]'"
_MIN_RERUN = (0, 41)


def require_rerun() -> None:
    """Raises ``ImportError`` naming the ``replay`` extra when the Rerun SDK is missing (or
    older than 0.41, whose API this module uses: ``rr.Scalars``, ``RecordingStream.set_time``)."""
    try:
        import rerun
    except ImportError as e:
        raise ImportError(f"3-D replays need the Rerun SDK (rerun-sdk): {REPLAY_EXTRA_HINT}") from e
    found = tuple(int(x) for x in re.findall(r"\d+", rerun.__version__)[:2])
    if found < _MIN_RERUN:
        raise ImportError(
            f"3-D replays need rerun-sdk >= {'.'.join(map(str, _MIN_RERUN))}, found {rerun.__version__}: "
            f"pip install -U 'swarm-env[replay]'"
        )


def group_name(g: int) -> str:
    """Subgroup g's name: ``front``, ``middle``, ``rear``, then ``group g``."""
    return GROUP_NAMES[g] if g < len(GROUP_NAMES) else f"group {g}"


def recording_path(directory: str | Path, policy: str, scenario: str | ScenarioConfig, seed: int) -> Path:
    """Where the recording of one episode goes: ``DIR/<policy>_<scenario>_seed<seed>.rrd``
    (``sb3:PATH.zip`` → the model's file stem, ``rllib:DIR`` → ``rllib_<name>``; a scenario
    given as a config → ``custom``)."""
    if policy.startswith("sb3:"):
        tag = Path(policy[4:]).stem
    elif policy.startswith("rllib:"):
        d = Path(policy[6:]).resolve()
        tag = "rllib_" + (d.parent.name if d.name == "checkpoint" else d.name).removeprefix("rllib_")
    else:
        tag = policy
    name = scenario if isinstance(scenario, str) else "custom"
    safe = re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{tag}_{name}_seed{seed}")
    return Path(directory) / f"{safe}.rrd"


def _quaternions(rot: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Unit quaternions (x, y, z, w) of rotation matrices ``rot`` (K, 3, 3)."""
    out = np.empty((len(rot), 4))
    for k, r in enumerate(rot):
        tr = r[0, 0] + r[1, 1] + r[2, 2]
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            q = (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
            q = 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s
        elif r[1, 1] > r[2, 2]:
            s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
            q = (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s
        else:
            s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
            q = (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s
        out[k] = q
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out


def sigma_ellipsoids(cov: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The 1σ ellipsoids of position covariances ``cov`` (K, 3, 3), m²: half sizes (K, 3), m
    (the square roots of the eigenvalues), and the rotations (K, 4) quaternions (x, y, z, w)
    taking the ellipsoid's axes to the eigenvectors, so that R·diag(half²)·Rᵀ = cov."""
    sym = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    w, v = np.linalg.eigh(sym)
    v = v.copy()
    flip = np.linalg.det(v) < 0  # a proper rotation (det +1)
    v[flip, :, 2] *= -1.0
    return np.sqrt(np.clip(w, 0.0, None)), _quaternions(v)


def formation_rms(trace: Trace) -> npt.NDArray[np.float64]:
    """Per frame, the RMS over live drones of the distance to the nominal slot, m (NaN when no
    drone is alive)."""
    err2 = np.sum((np.asarray(trace["drones"], np.float64) - trace["slots"]) ** 2, axis=2)
    alive = np.asarray(trace["alive"], bool)
    n = alive.sum(axis=1)
    out = np.full(len(n), np.nan)
    some = n > 0
    out[some] = np.sqrt(np.where(alive, err2, 0.0).sum(axis=1)[some] / n[some])
    return out


def _markdown(title: str, metrics: Mapping[str, Any] | None) -> str:
    lines = [f"# {title}", "", "World frame: x forward, y left, z up; metres, seconds.", ""]
    if metrics:
        lines += ["| metric | value |", "|---|---|"]
        for k in sorted(metrics):
            v = metrics[k]
            if v is None:
                v = "–"
            elif isinstance(v, float):
                v = f"{v:.4g}" if math.isfinite(v) else "∞" if v > 0 else "–"
            elif isinstance(v, list):
                v = ", ".join(f"{x:.3g}" if isinstance(x, float) else str(x) for x in v)
            lines.append(f"| {k} | {v} |")
    return "\n".join(lines)


def swarm_blueprint(start: npt.ArrayLike, *, view_only: bool = False) -> rrb.Blueprint:
    """The recordings' layout: the 3-D view beside the metric series, the events and the
    episode's document. Its camera starts behind the swarm's first position ``start`` (m,
    world frame), to its right, and follows the drones (the obstacles start ≈ 100 m away: a view
    fitted to everything shows dots). ``view_only``: the 3-D view alone, every panel collapsed
    (for screenshots)."""
    import rerun.blueprint as rrb

    start = np.asarray(start, np.float64)
    view = rrb.Spatial3DView(
        origin="/world",
        name="swarm (x forward, y left, z up; m)",
        eye_controls=rrb.EyeControls3D(
            position=start + np.array([-22.0, -24.0, 12.0]),
            look_target=start,
            tracking_entity="/world/drones",
        ),
    )
    if view_only:
        return rrb.Blueprint(view, collapse_panels=True)
    return rrb.Blueprint(
        rrb.Horizontal(
            view,
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/metrics", name="distances (m)"),
                rrb.TimeSeriesView(origin="/status", name="phase, PSO runs, crashed drones"),
                rrb.TextLogView(origin="/events", name="events"),
                rrb.TextDocumentView(origin="/episode", name="episode"),
            ),
            column_shares=[3, 2],
        ),
    )


def write_recording(
    path: str | Path,
    trace: Trace,
    scenario: ScenarioConfig,
    *,
    metrics: Mapping[str, Any] | None = None,
    title: str | None = None,
) -> Path:
    """Writes one episode as a Rerun recording at ``path`` (``.rrd``; parent directories are
    created) and returns the path. The entity paths are the module's (see :mod:`swarm_env.replay`).

    ``trace`` holds per-frame arrays (T frames, N drones, M obstacles, G subgroups; positions in
    m, world frame x forward, y left, z up): required ``t`` (T,) s, ``drones`` (T, N, 3),
    ``alive`` (T, N); used when present ``slots`` (T, N, 3), ``obstacles``, ``estimates`` (T, M,
    3), ``estimate_cov`` (T, M, 3, 3) m², ``predictions`` (T, M, P, 3), ``shift`` (T, G, 3),
    ``plans`` (T, N, N_h + 1, 3), ``phase``, ``pso_ran``, ``onset`` (T,), ``causes`` (T, N)
    (the env's cause codes of the step after each frame), ``min_obstacle_distance`` (T,) m.
    NaN rows (no estimate, no plan) are left out of their frame. ``scenario`` gives Ts, the
    subgroups, the safety radius (the obstacles' spheres) and the drone size; ``metrics``
    (the episode's) goes into the ``episode`` document; ``title`` names the recording."""
    require_rerun()
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    title = title or path.stem
    t = np.asarray(trace["t"], np.float64)
    drones = np.asarray(trace["drones"], np.float64)
    alive = np.asarray(trace["alive"], bool)
    n = alive.shape[1]
    g_n = scenario.swarm.n_groups
    per = max(n // max(g_n, 1), 1)
    group = np.minimum(np.arange(n) // per, g_n - 1)

    rec = rr.RecordingStream(APPLICATION_ID)
    start = drones[0][alive[0]].mean(axis=0) if alive[0].any() else drones[0].mean(axis=0)
    blueprint = swarm_blueprint(start)
    rec.save(path, default_blueprint=blueprint)
    rec.send_recording_name(title)
    _log_static(rec, scenario, g_n, title, metrics)
    _log_series(rec, trace, scenario, alive)
    _log_events(rec, trace, scenario, group)
    _log_frames(rec, trace, scenario, t, drones, alive, group)
    rec.flush()
    rec.disconnect()
    return path


def _log_static(
    rec: rr.RecordingStream, scenario: ScenarioConfig, g_n: int, title: str, metrics: Mapping[str, Any] | None
) -> None:
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.FLU, static=True)
    classes = [rr.AnnotationInfo(id=g, label=group_name(g), color=GROUP_RGB[g % len(GROUP_RGB)]) for g in range(g_n)]
    classes.append(rr.AnnotationInfo(id=CRASHED_CLASS, label="crashed", color=CRASHED_RGB))
    rec.log("world", rr.AnnotationContext(classes), static=True)
    rec.log("episode", rr.TextDocument(_markdown(title, metrics), media_type=rr.MediaType.MARKDOWN), static=True)
    series = {
        "metrics/min_obstacle_distance_m": ("min drone–obstacle distance (m)", (31, 119, 180)),
        "metrics/formation_rms_m": ("formation RMS (m)", (44, 160, 44)),
        "metrics/safety_radius_m": (f"safety radius r = {scenario.safety_radius_m:g} m", OBSTACLE_RGB),
        "status/phase": ("phase (0 cruise, 1 avoiding, 2 returning)", (148, 103, 189)),
        "status/pso_runs": ("PSO runs so far", (255, 127, 14)),
        "status/crashed_drones": ("drones lost so far", OBSTACLE_RGB),
    }
    for entity, (name, color) in series.items():
        rec.log(entity, rr.SeriesLines(names=name, colors=color), static=True)


def _send_scalars(rec: rr.RecordingStream, entity: str, t: npt.NDArray[np.float64], v: npt.ArrayLike) -> None:
    import rerun as rr

    ks = np.arange(len(t), dtype=np.int64)
    rec.send_columns(
        entity,
        indexes=[rr.TimeColumn("step", sequence=ks), rr.TimeColumn("sim_time", duration=t)],
        columns=rr.Scalars.columns(scalars=np.asarray(v, np.float64)),
    )


def _log_series(rec: rr.RecordingStream, trace: Trace, scenario: ScenarioConfig, alive: npt.NDArray[np.bool_]) -> None:
    t = np.asarray(trace["t"], np.float64)
    if "min_obstacle_distance" in trace:
        d = np.asarray(trace["min_obstacle_distance"], np.float64)
        _send_scalars(rec, "metrics/min_obstacle_distance_m", t, np.where(np.isfinite(d), d, np.nan))
    if "slots" in trace:
        _send_scalars(rec, "metrics/formation_rms_m", t, formation_rms(trace))
    _send_scalars(rec, "metrics/safety_radius_m", t, np.full(len(t), scenario.safety_radius_m))
    if "phase" in trace:
        _send_scalars(rec, "status/phase", t, trace["phase"])
    if "pso_ran" in trace:
        _send_scalars(rec, "status/pso_runs", t, np.cumsum(trace["pso_ran"].astype(np.int64)))
    _send_scalars(rec, "status/crashed_drones", t, (~alive).sum(axis=1))


def _set_time(rec: rr.RecordingStream, k: int, t: float) -> None:
    rec.set_time("step", sequence=k)
    rec.set_time("sim_time", duration=t)


def _log_events(rec: rr.RecordingStream, trace: Trace, scenario: ScenarioConfig, group: npt.NDArray[np.int64]) -> None:
    import rerun as rr

    t = np.asarray(trace["t"], np.float64)
    events: list[tuple[int, float, str, str]] = []
    phase = np.asarray(trace["phase"]) if "phase" in trace else None
    onset = np.asarray(trace["onset"], bool) if "onset" in trace else None
    if phase is not None and onset is None:
        onset = (phase == 1) & (np.concatenate([[0], phase[:-1]]) == 0)
    for k in range(len(t)):
        if onset is not None and onset[k]:
            events.append((k, t[k], "WARN", "trigger: an obstacle estimate entered the trigger zone"))
        if "pso_ran" in trace and trace["pso_ran"][k]:
            events.append((k, t[k], "DEBUG", "PSO run: the subgroup shifts were re-planned"))
        if phase is not None and k > 0 and phase[k] != phase[k - 1]:
            if phase[k] == 2:
                events.append((k, t[k], "INFO", "return to formation starts (eq. 13)"))
            elif phase[k] == 0:  # (from avoiding when the return completes within its first step)
                events.append((k, t[k], "INFO", "back in formation: the avoidance period ends"))
    if "causes" in trace:
        causes = np.asarray(trace["causes"])
        for k, i in zip(*np.nonzero(causes)):
            why = CAUSE_TEXT.get(int(causes[k, i]), "crashed (cause not attributed)")
            text = f"drone {i} ({group_name(int(group[i]))} subgroup) lost: {why}"
            events.append((int(k) + 1, t[k] + scenario.ts, "ERROR", text))
    for k, tk, level, text in sorted(events, key=lambda e: e[0]):
        _set_time(rec, k, tk)
        rec.log("events", rr.TextLog(text, level=level))


def _log_frames(
    rec: rr.RecordingStream,
    trace: Trace,
    scenario: ScenarioConfig,
    t: npt.NDArray[np.float64],
    drones: npt.NDArray[np.float64],
    alive: npt.NDArray[np.bool_],
    group: npt.NDArray[np.int64],
) -> None:
    import rerun as rr

    r_drone = 0.5 * scenario.drone_collision_distance_m
    r_obs = scenario.safety_radius_m
    slots = trace.get("slots")
    shift = trace.get("shift")
    plans = trace.get("plans")
    obstacles = trace.get("obstacles")
    estimates = trace.get("estimates")
    cov = trace.get("estimate_cov")
    preds = trace.get("predictions")
    m = 0 if obstacles is None else obstacles.shape[1]
    obstacle_labels = [f"obstacle {j}" for j in range(m)]
    for k in range(len(t)):
        _set_time(rec, k, float(t[k]))
        cls = np.where(alive[k], group, CRASHED_CLASS)
        rec.log("world/drones", rr.Points3D(drones[k], radii=r_drone, class_ids=cls, show_labels=False))
        if slots is not None:
            rec.log("world/formation/slots", rr.Points3D(slots[k], radii=0.1, colors=SLOT_RGB))
            if shift is not None:
                targets = slots[k] + shift[k][group]
                rec.log("world/formation/targets", rr.Points3D(targets, radii=0.15, class_ids=group, show_labels=False))
        if plans is not None:
            ok = np.all(np.isfinite(plans[k]), axis=(1, 2))
            # One array is Rerun's fast path; a list keeps an empty strip where a plan is missing.
            strips = plans[k] if ok.all() else [p if o else np.zeros((0, 3)) for p, o in zip(plans[k], ok)]
            rec.log("world/mpc_plans", rr.LineStrips3D(strips, radii=0.04, class_ids=group, show_labels=False))
        if obstacles is not None:
            rec.log(
                "world/obstacles",
                rr.Ellipsoids3D(
                    centers=obstacles[k],
                    half_sizes=np.full((m, 3), r_obs),
                    colors=OBSTACLE_RGB,
                    fill_mode="solid",
                    labels=obstacle_labels,
                ),
            )
        if estimates is not None:
            ok = np.all(np.isfinite(estimates[k]), axis=1)
            if cov is not None:
                ok &= np.all(np.isfinite(cov[k]), axis=(1, 2))
                half, quat = sigma_ellipsoids(cov[k][ok])
            else:
                half, quat = np.full((int(ok.sum()), 3), 0.2), np.tile([0.0, 0.0, 0.0, 1.0], (int(ok.sum()), 1))
            rec.log(
                "world/estimates",
                rr.Ellipsoids3D(
                    centers=estimates[k][ok],
                    half_sizes=half,
                    quaternions=quat,
                    colors=ESTIMATE_RGB,
                    labels=[f"estimate of obstacle {j}" for j in np.nonzero(ok)[0]],
                    show_labels=False,
                ),
            )
        if preds is not None:
            ok = np.all(np.isfinite(preds[k]), axis=(1, 2))
            rec.log(
                "world/predictions",
                rr.LineStrips3D(
                    preds[k][ok],
                    radii=0.06,
                    colors=PREDICTION_RGB,
                    labels=[f"prediction of obstacle {j}" for j in np.nonzero(ok)[0]],
                    show_labels=False,
                ),
            )


def record_expert_episode(
    path: str | Path,
    scenario: str | ScenarioConfig = "paper",
    policy: str = "pso-mpc",
    seed: int = 0,
    *,
    title: str | None = None,
    **overrides: Any,
) -> tuple[dict[str, Any], Path]:
    """Flies one expert episode (:func:`swarm_env.expert.run_expert_episode` with the trace
    on: the same episode as without it, bit for bit) and writes its recording at ``path``
    (``title``: the recording's name, by default policy, scenario and seed). Returns
    ``(metrics, path)``; ``overrides`` replace scenario fields (:func:`swarm_env.config.make_config`)."""
    from swarm_env.expert import run_expert_episode

    require_rerun()
    cfg = make_config(scenario, **overrides)
    metrics, trace = run_expert_episode(cfg, policy, seed=seed, record=True)
    if title is None:
        title = f"{policy} on {scenario if isinstance(scenario, str) else 'a custom scenario'}, seed {seed}"
    return metrics, write_recording(path, trace, cfg, metrics=metrics, title=title)


class EnvRecorder:
    """Records an episode's trace from the env itself, for policies that are not the expert.

    Call :meth:`capture` with the env's core (``env.core`` of a
    :class:`swarm_env.SwarmParallelEnv`) at every step before the policy's action, and
    :meth:`finish` once the episode has ended; :meth:`trace` then holds the arrays
    :func:`write_recording` reads: ``t``, ``drones``, ``alive``, ``slots``, ``obstacles``,
    ``estimates``, ``predictions`` (each estimate's constant-velocity path over the env's
    horizon N_h, l = 0 … N_h), ``min_obstacle_distance``, ``causes`` and, with
    ``range_bearing`` sensing, ``estimate_cov`` (the tracks' covariance; the env does not expose
    the ``position`` sensing filters' covariance, so their ellipsoids are left out). Causes come
    from the episode's collision counts: drones lost to different causes in the same step get
    :data:`CAUSE_UNATTRIBUTED`. Positions in m, world frame (x forward, y left, z up)."""

    def __init__(self) -> None:
        self.config: ScenarioConfig | None = None
        self._rows: dict[str, list[npt.NDArray[Any]]] = {}
        self._prev: tuple[npt.NDArray[np.bool_], tuple[int, int, int]] | None = None
        self._causes: list[npt.NDArray[np.uint8]] = []

    def _push(self, key: str, v: npt.ArrayLike) -> None:
        self._rows.setdefault(key, []).append(np.asarray(v))

    @staticmethod
    def _counts(core: _core.CoreEnv) -> tuple[int, int, int]:
        m = core.metrics()
        return int(m["obstacle_collisions"]), int(m["drone_collisions"]), int(m["out_of_bounds"])

    def _lost(self, core: _core.CoreEnv) -> None:
        """The causes of the step since the last capture (from the alive flags and counts)."""
        alive = np.asarray(core.alive(), bool)
        counts = self._counts(core)
        if self._prev is not None:
            was, before = self._prev
            lost = was & ~alive
            grew = [c for c, (a, b) in zip((1, 2, 3), zip(counts, before)) if a > b]
            code = grew[0] if len(grew) == 1 else CAUSE_UNATTRIBUTED
            self._causes.append(np.where(lost, code, 0).astype(np.uint8))
        self._prev = (alive, counts)

    def capture(self, core: _core.CoreEnv) -> None:
        """Records the state at the core's current step (call before the policy acts)."""
        if self.config is None:
            self.config = ScenarioConfig.from_core(json.loads(core.config_json()))
        cfg = self.config
        self._lost(core)
        pos, _, slots = core.drone_states()
        alive = np.asarray(core.alive(), bool)
        true, est, vel, _ = core.obstacle_states()
        m = len(true)
        e, v, c = np.full((m, 3), np.nan), np.full((m, 3), np.nan), np.full((m, 3, 3), np.nan)
        if cfg.sensor.model != "range_bearing":  # one filter per obstacle, in obstacle order
            e, v = est[:m], vel[:m]
        elif len(est):  # per obstacle, the nearest confirmed track (as the expert's trace)
            rows = np.argmin(np.linalg.norm(est[None, :, :] - true[:, None, :], axis=2), axis=1)
            e, v = est[rows], vel[rows]
            c = np.asarray(core.tracks()["covariance"])[rows, :3, :3]
        lsteps = np.arange(cfg.horizon + 1) * cfg.ts
        self._push("t", core.step_index * cfg.ts)
        self._push("drones", pos)
        self._push("alive", alive)
        self._push("slots", slots)
        self._push("obstacles", true)
        self._push("estimates", e)
        self._push("predictions", e[:, None, :] + v[:, None, :] * lsteps[None, :, None])
        if cfg.sensor.model == "range_bearing":
            self._push("estimate_cov", c)
        d = np.linalg.norm(pos[alive][:, None, :] - true[None, :, :], axis=2)
        self._push("min_obstacle_distance", float(d.min()) if d.size else math.inf)

    def finish(self, core: _core.CoreEnv) -> None:
        """Records the causes of the episode's last step (call once it has ended)."""
        self._lost(core)

    def trace(self) -> dict[str, npt.NDArray[Any]]:
        """The recorded arrays, one row per captured step."""
        out = {k: np.stack(v) for k, v in self._rows.items()}
        if out:
            n = out["alive"].shape[1]
            causes = self._causes + [np.zeros(n, np.uint8)] * (len(out["t"]) - len(self._causes))
            out["causes"] = np.stack(causes[: len(out["t"])])
        return out


class RecordingRunner(EpisodeRunner):
    """A learned policy's episode runner (``sb3:``/``rllib:``,
    :class:`swarm_env.integrations.policy_runner.EpisodeRunner`) that flies the same episode
    and feeds every step to ``recorder`` (an :class:`EnvRecorder`) before the policy decides."""

    def __init__(self, inner: EpisodeRunner, recorder: EnvRecorder) -> None:
        self.inner = inner
        self.recorder = recorder
        self.meta = inner.meta
        self.shield = inner.shield
        self.obstacle_slots = inner.obstacle_slots
        self.missing_sidecar = inner.missing_sidecar
        self._core: _core.CoreEnv | None = None

    def scenario(self, cfg: ScenarioConfig) -> ScenarioConfig:
        return self.inner.scenario(cfg)

    def model_obs_dim(self) -> int | None:
        return self.inner.model_obs_dim()

    def model_sizes(self) -> tuple[int | None, int | None]:
        return self.inner.model_sizes()

    def check_actions(self, core: Any) -> None:
        self.inner.check_actions(core)

    def start(self, core: Any) -> Decide:
        decide = self.inner.start(core)
        self._core = core

        def recorded(obs: np.ndarray) -> np.ndarray:
            self.recorder.capture(core)
            return decide(obs)

        return recorded

    def __call__(self, cfg: ScenarioConfig, seed: int) -> dict[str, Any]:
        m = super().__call__(cfg, seed)
        if self._core is not None:
            self.recorder.finish(self._core)
        return m
