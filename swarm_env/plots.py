"""Figures of expert episodes, in the spirit of the paper's Figs. 2–6.

Every function takes ``runs``: a mapping label → trace (from
:func:`swarm_env.expert.run_expert_episode` with ``record=True``), draws one figure with a
panel (or a curve) per run, and saves it as PNG.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Trace = Mapping[str, npt.NDArray[Any]]
"""A recorded episode: ``run_expert_episode(..., record=True)``'s per-step arrays by name."""

GROUP_NAMES = ("front", "middle", "rear")
GROUP_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:olive")


def _plt() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _group_name(g: int) -> str:
    return GROUP_NAMES[g] if g < len(GROUP_NAMES) else f"group {g}"


def _groups(trace: Trace) -> tuple[int, int]:
    g = trace["shift"].shape[1]
    return g, trace["drones"].shape[1] // g


def _group_lines(ax: Axes, t: npt.NDArray[Any], series: npt.NDArray[Any], g_n: int) -> None:
    """One line per subgroup, drawn rear first and wider so that coinciding curves (e.g. the
    middle and rear subgroups both at cruise altitude) stay visible: each shows as a band
    around the next one; the middle subgroup is dashed. ``series`` is (T, G): column g is
    subgroup g's curve."""
    for g in reversed(range(g_n)):
        ax.plot(
            t,
            series[:, g],
            color=GROUP_COLORS[g % 6],
            lw=1.6 + 1.4 * g,
            ls="--" if g == 1 else "-",
            label=f"{_group_name(g)} subgroup",
            zorder=3 + g_n - g,
        )


def _shared_legend(fig: Figure, axes: Iterable[Axes], bottom: float) -> None:
    """One legend for the whole figure, below the panels (over them it would hide curves)."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    order = sorted(seen, key=lambda lab: (not lab.endswith("subgroup"), lab))
    fig.legend([seen[k] for k in order], order, loc="lower center", ncol=min(len(order), 4), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, bottom, 1, 1))


def _events(ax: Axes, trace: Trace) -> None:
    """Trigger onsets, PSO runs, return start/end as vertical marks."""
    t, phase, pso = trace["t"], trace["phase"], trace["pso_ran"]
    prev = np.concatenate([[0], phase[:-1]])
    labels: set[str] = set()

    def mark(x: float, **kw: Any) -> None:
        lab = kw.pop("label")
        ax.axvline(x, label=None if lab in labels else lab, **kw)
        labels.add(lab)

    for k in np.nonzero((phase == 1) & (prev == 0))[0]:
        mark(t[k], color="red", ls="--", lw=1.2, label="trigger onset")
    for k in np.nonzero((phase == 2) & (prev != 2))[0]:
        mark(t[k], color="purple", ls=":", lw=1.2, label="return starts (eq. 13)")
    for k in np.nonzero((phase == 0) & (prev == 2))[0]:
        mark(t[k], color="black", ls="-.", lw=1.0, label="back in formation")
    for k in np.nonzero(pso)[0]:
        mark(t[k], color="grey", ls="-", lw=0.5, alpha=0.5, label="PSO run")


def plot_trajectories_3d(runs: Mapping[str, Trace], path: str | Path) -> Path:
    """3-D trajectories of all drones (by subgroup) and obstacles (true paths)."""
    plt = _plt()
    fig = plt.figure(figsize=(7 * len(runs), 6))
    for p, (label, tr) in enumerate(runs.items(), start=1):
        ax = fig.add_subplot(1, len(runs), p, projection="3d")
        g_n, m = _groups(tr)
        d = tr["drones"]
        # The subgroups fly the same path 10 m apart, so their lines coincide: distinct dash
        # styles keep every subgroup visible where they overlap, and a marker at each drone's
        # final position shows the formation at the end.
        styles = ("-", (0, (5, 3)), (0, (1, 2)), "-.")
        for i in range(d.shape[1]):
            g = i // m
            ax.plot(
                d[:, i, 0],
                d[:, i, 1],
                d[:, i, 2],
                color=GROUP_COLORS[g % 6],
                lw=1.1,
                ls=styles[g % len(styles)],
                zorder=3 + g_n - g,
                label=f"{_group_name(g)} subgroup" if i % m == 0 else None,
            )
            ax.scatter(*d[-1, i], color=GROUP_COLORS[g % 6], s=10, depthshade=False)
        for j in range(tr["obstacles"].shape[1]):
            o = tr["obstacles"][:, j]
            ax.plot(o[:, 0], o[:, 1], o[:, 2], color="red", lw=2.0, ls="--", label="obstacles" if j == 0 else None)
            ax.scatter(*o[0], color="red", marker="o", s=20)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"{label}: 3-D trajectories")
        ax.legend(loc="upper left", fontsize=8)
        ax.view_init(elev=25, azim=-60)
    fig.tight_layout()
    return _save(fig, path)


def plot_altitude(runs: Mapping[str, Trace], path: str | Path) -> Path:
    """Mean altitude of each subgroup over time, with trigger, PSO and return events."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(runs), figsize=(7 * len(runs), 4.2), sharey=True, squeeze=False)
    for ax, (label, tr) in zip(axes[0], runs.items()):
        g_n, m = _groups(tr)
        z = tr["drones"][:, :, 2]
        _group_lines(ax, tr["t"], z.reshape(len(z), g_n, m).mean(axis=2), g_n)
        _events(ax, tr)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("altitude z (m)")
        ax.set_title(f"{label}: altitude per subgroup")
        ax.grid(alpha=0.3)
    _shared_legend(fig, axes[0], 0.14)
    return _save(fig, path)


def plot_min_distance(
    runs: Mapping[str, Trace],
    path: str | Path,
    safety_radius: float = 1.0,
    d_min: float | Mapping[str, float] = 2.0,
    continuous_min: Mapping[str, float] | None = None,
) -> Path:
    """Minimum drone–obstacle distance (true, 3-D) over time for every run.

    ``d_min``: the expert's d_min (eq. 7), one value or one per run (the variants differ);
    ``continuous_min``: per run, the continuous closest approach between control steps
    (``metrics["min_obstacle_distance_continuous_m"]``), quoted in the legend next to the
    sampled minimum, which is marked on its curve."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5.0))
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for (label, tr), c in zip(runs.items(), colors):
        d = np.where(np.isfinite(tr["min_obstacle_distance"]), tr["min_obstacle_distance"], np.nan)
        k = int(np.nanargmin(d))
        text = f"{label}: min {d[k]:.2f} m sampled"
        if continuous_min is not None and label in continuous_min and np.isfinite(continuous_min[label]):
            text += f", {continuous_min[label]:.2f} m continuous"
        ax.plot(tr["t"], d, color=c, lw=1.8, label=text)
        ax.plot(tr["t"][k], d[k], "o", color=c, ms=6, mec="black", mew=0.6, zorder=5)
    ax.axhline(safety_radius, color="red", ls="--", label=f"safety radius r = {safety_radius:g} m")
    if isinstance(d_min, Mapping):
        for (label, value), c in zip(d_min.items(), colors):
            ax.axhline(value, color=c, ls=":", lw=1.4, label=f"d_min = {value:g} m ({label})")
    else:
        ax.axhline(d_min, color="grey", ls=":", label=f"d_min = {d_min:g} m")
    ax.set_ylim(0, 30)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("min distance to an obstacle (m)")
    ax.set_title("Minimum drone–obstacle distance (sampled at the control steps; dots: minima)")
    ax.grid(alpha=0.3)
    # Below the axes: over them it would hide the curves.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def plot_shifts(runs: Mapping[str, Trace], path: str | Path) -> Path:
    """Each subgroup's commanded shift Δc (y and z components) over time."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(runs), figsize=(7 * len(runs), 6), sharex=True, squeeze=False)
    for col, (label, tr) in enumerate(runs.items()):
        g_n, _ = _groups(tr)
        for row, (c, name) in enumerate(((1, "Δc_y (m)"), (2, "Δc_z (m)"))):
            ax = axes[row][col]
            _group_lines(ax, tr["t"], tr["shift"][:, :, c], g_n)
            _events(ax, tr)
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
            if row == 0:
                # Two lines: at 7 in per panel a one-line title is cut off.
                ax.set_title(f"{label}: commanded subgroup shifts\n(reference offset at the horizon end)")
            else:
                ax.set_xlabel("time (s)")
    _shared_legend(fig, axes.ravel(), 0.08)
    return _save(fig, path)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
