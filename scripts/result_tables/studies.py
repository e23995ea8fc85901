"""Tables of the design studies: the expert's tuning and contacts, the reward study, the quadrotor expert's tuning."""

from __future__ import annotations

import csv
import json
import re
import statistics
import sys
from collections.abc import Callable
from typing import Any

from ._common import RESULTS, ROOT, load

if str(ROOT / "baselines") not in sys.path:
    sys.path.insert(0, str(ROOT / "baselines"))
from aggregate import aggregate, cell


def _caption(*rels: str) -> str:
    links = ", ".join(f"[`docs/results/{rel}`](docs/results/{rel})" for rel in rels)
    return f"*Rendered from {links}.*"


def _count(entry: dict[str, Any]) -> str:
    """Colliding episodes, the drone–drone ones in brackets."""
    k, dd = int(entry["collision_episodes"]), int(entry["drone_drone_episodes"])
    return f"{k} ({dd})" if dd else str(k)


def _bold(text: str, on: bool) -> str:
    return f"**{text}**" if on else text


def _per_seed(rs: list[dict[str, Any]], key: str, fmt: str = "{:.2f}") -> str:
    """One figure per training seed, ``a / b / c``."""
    return " / ".join(fmt.format(r[key]) for r in rs)


def _validation_expert_row(rel: str, seeds: list[int], lead: str, fmt: str = "{:.2f}", after_rate: str = "") -> str:
    """The adaptive expert's row on the same validation seeds (``SystemExit`` if they differ):
    ``lead``, the collision rate, ``after_rate`` cells, formation RMS, min distance."""
    e = load(rel)
    if list(e["seeds"]) != list(seeds):
        raise SystemExit(f"{rel}: not on the validation seeds")
    rate = fmt.format(e["collision_rate"])
    return (
        f"| {lead} | {rate} |{after_rate} {e['formation_rms_m']['mean']:.2f} "
        f"| {e['min_obstacle_distance_continuous_m']['mean']:.2f} |"
    )


def _tuning_cells(run: dict[str, Any]) -> tuple[str, str]:
    r, h, p = run["random"], run["hard"], run["paper"]
    rms = f"{r['formation_rms_m']:.2f} / {h['formation_rms_m']:.2f}"
    paper = f"{p['min_obstacle_distance_continuous_m']:.2f} / {p['formation_rms_m']:.2f}"
    return rms, paper


def _same_counts(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return all(_count(a[sc]) == _count(b[sc]) for sc in ("random", "hard"))


def load_list(rel: str) -> list[dict[str, Any]]:
    return list(json.loads((RESULTS / rel).read_text()))


# --- The expert's tuning ------------------------------------------------------------------------

SETTLING = "expert/tuning/settling_separation_turn.json"
# (settle_steps, subgroup_separation_m, turn_prediction, episodes) of superseded defaults v2.
V2_RUN = (20, 2.5, False, 6000)


def settling_table() -> list[str]:
    """One row per configuration and N; a configuration run twice is shown once (its last run)."""
    last: dict[tuple[int, float, bool, int], dict[str, Any]] = {}
    for run in load(SETTLING)["runs"]:
        f = run["fields"]
        key = (int(f["settle_steps"]), float(f["subgroup_separation_m"]), bool(f["turn_prediction"]))
        key4 = (*key, int(run["episodes_each"]))
        if key4 in last and not _same_counts(last[key4], run):
            raise SystemExit(f"{SETTLING}: the repeated runs of {key4} differ in their counts")
        last[key4] = run
    lines = [
        "| N_s | d_sep (m) | turn prediction | N | `random` | `hard` | formation RMS `random` / `hard` (m) "
        "| paper scenario min dist / RMS (m) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (ns, dsep, turn, n), run in sorted(last.items(), key=lambda kv: (kv[0][3], kv[0][1], kv[0][2], kv[0][0])):
        b = (ns, dsep, turn, n) == V2_RUN
        rms, paper = _tuning_cells(run)
        cells = [str(ns), f"{dsep:g}", "on" if turn else "–"]
        lines.append(
            "| "
            + " | ".join(_bold(c, b) for c in cells)
            + f" | {n:,} | {_bold(_count(run['random']), b)} | {_bold(_count(run['hard']), b)} | {rms} | {paper} |"
        )
    lines += ["", _caption(SETTLING)]
    return lines


COASTING = "expert/tuning/turn_coasting_consistency_repulsion.json"
_TURN_COAST = {"turn_prediction": True, "coast_through_dropouts": True}
_REP_25 = {"repulsion_distance_m": 2.5, "k_rep": 20}
# (row label, first seed, overrides, a word of the run's note that tells two runs apart, or None).
COASTING_ROWS: tuple[tuple[str, int, dict[str, Any], str | None], ...] = (
    ("superseded defaults v2", 2_006_000, {}, "themselves"),
    ("v2 + turn prediction + coasting", 2_006_000, _TURN_COAST, None),
    ("v2 + turn prediction + coasting", 2_000_000, _TURN_COAST, None),
    ("v2 + coasting (turn prediction off: holds â)", 2_000_000, {"coast_through_dropouts": True}, None),
    ("v2 + turn + coasting + κ = 1", 2_006_000, {"plan_consistency_weight": 1}, None),
    ("v2 + turn + coasting + κ = 5", 2_006_000, {"plan_consistency_weight": 5}, None),
    ("v2 + turn + coasting + κ = 20", 2_006_000, {"plan_consistency_weight": 20}, None),
    ("v2 + turn + coasting + repulsion 2.5 m / 20", 2_006_000, _REP_25, None),
    ("v2 + turn + coasting + κ = 1 + repulsion 2.5 m / 20", 2_006_000, {"plan_consistency_weight": 1, **_REP_25}, None),
    ("**the defaults**: v2 + turn + coasting + κ = 1 + repulsion 3 m / 30", 2_006_000, {}, "adopted"),
)
# The defaults' run as overrides on v2 + turn + coasting + κ = 1: the same as the defaults' row.
COASTING_DEFAULTS_AGAIN = (2_006_000, {"repulsion_distance_m": 3.0, "k_rep": 30})


def _coasting_run(runs: list[dict[str, Any]], seed: int, overrides: dict[str, Any], word: str | None) -> int:
    found = [
        i
        for i, r in enumerate(runs)
        if r["seeds"][0] == seed and r["overrides"] == overrides and (word is None or word in r.get("note", ""))
    ]
    if len(found) != 1:
        raise SystemExit(f"{COASTING}: {len(found)} runs match seed {seed}, overrides {overrides}, note {word!r}")
    return found[0]


def coasting_table() -> list[str]:
    runs = load(COASTING)["runs"]
    lines = [
        "| configuration | seeds, N | `random` | `hard` | formation RMS `random` / `hard` (m) "
        "| paper scenario min dist / RMS (m) |",
        "|---|---|---|---|---|---|",
    ]
    used = set()
    for label, seed, overrides, word in COASTING_ROWS:
        i = _coasting_run(runs, seed, overrides, word)
        used.add(i)
        run = runs[i]
        b = label.startswith("**")
        rms, paper = _tuning_cells(run)
        lines.append(
            f"| {label} | {seed:,}+, {int(run['episodes_each']):,} | {_bold(_count(run['random']), b)} "
            f"| {_bold(_count(run['hard']), b)} | {rms} | {paper} |"
        )
    again = _coasting_run(runs, *COASTING_DEFAULTS_AGAIN, None)
    defaults = runs[_coasting_run(runs, *COASTING_ROWS[-1][1:])]
    if not _same_counts(runs[again], defaults):
        raise SystemExit(f"{COASTING}: the defaults' two runs differ in their counts")
    used.add(again)
    if len(used) != len(runs):
        raise SystemExit(f"{COASTING}: runs not in the table: {sorted(set(range(len(runs))) - used)}")
    lines += ["", _caption(COASTING)]
    return lines


# --- The expert's contacts ----------------------------------------------------------------------

SUBGROUPS = ("front", "middle", "rear")
MOTIONS = {
    "constant_velocity": "constant velocity",
    "constant_turn": "constant turn",
    "random_accel": "random acceleration",
}
VERDICTS = {"avoidable": "avoidable from the zone entry"}


def _contact_cells(c: dict[str, Any]) -> list[str]:
    g = int(c["group"])
    group = f"{SUBGROUPS[g]} subgroup" if g < len(SUBGROUPS) else f"subgroup {g}"
    warning = "–" if c["warning_s"] is None else f"{c['warning_s']:.1f} s"
    return [
        f"`{c['scenario']}` {int(c['seed']):,}",
        f"drone {c['drone']} ({group}) – obstacle {c['obstacle']}, {c['min_distance_m']:.2f} m",
        f"{MOTIONS.get(c['obstacle_motion'], c['obstacle_motion'])}, {c['obstacle_speed_mps']:.0f} m/s",
        warning,
        f"{c['closing_speed_mps']:.0f} m/s",
        f"{c['estimate_error_m']:.2f} m",
        str(len(c["obstacles_in_zone"])),
        VERDICTS.get(c["verdict"], c["verdict"]),
    ]


_CONTACT_HEADER = (
    "scenario, seed | contact (closest distance) | obstacle | warning | closing speed | estimate error "
    "| obstacles in the zone | verdict (offline check) |"
)

# The defaults' analysed sets (each folder's collisions.json).
DEFAULT_SETS = ("expert/design", "expert/check_3000000", "expert/check_5000000", "expert/check_6000000_10k")


def contacts_table() -> list[str]:
    lines = ["| " + _CONTACT_HEADER, "|---|---|---|---|---|---|---|---|"]
    empty = []
    for folder in DEFAULT_SETS:
        contacts = load(f"{folder}/collisions.json")["contacts"]
        if not contacts:
            empty.append(f"{folder}/collisions.json")
        for c in contacts:
            lines.append("| " + " | ".join(_contact_cells(c)) + " |")
    with_contacts = [f"{f}/collisions.json" for f in DEFAULT_SETS if f"{f}/collisions.json" not in empty]
    lines.append("")
    caption = _caption(*with_contacts)
    if empty:
        links = ", ".join(f"[`docs/results/{rel}`](docs/results/{rel})" for rel in empty)
        caption = caption[:-2] + f"; {links} list no contact.*"
    lines.append(caption)
    return lines


# (configuration, folder under expert/design) of the superseded configurations.
SUPERSEDED = (
    ("superseded defaults v2", "superseded_defaults_v2"),
    ("superseded defaults v1", "superseded_defaults_v1"),
)


def _drone_drone_rows(label: str, folder: str, contact_seeds: set[int]) -> list[str]:
    """The colliding episodes without a drone–obstacle contact: drone–drone, from the per-episode CSV."""
    rows = []
    for scenario in ("random", "hard"):
        rel = f"expert/design/{folder}/{scenario}_pso-mpc"
        seeds = [int(s) for s in load(f"{rel}.json")["colliding_seeds"] if int(s) not in contact_seeds]
        if not seeds:
            continue
        with (RESULTS / f"{rel}.csv").open() as fh:
            episodes = {int(r["seed"]): r for r in csv.DictReader(fh)}
        for seed in seeds:
            e = episodes[seed]
            if int(e["drone_collisions"]) == 0:
                raise SystemExit(f"{rel}.csv: seed {seed} collides, with neither an obstacle contact nor a drone")
            rows.append(
                f"| {label} | `{scenario}` {seed:,} | drone–drone, closest pair {float(e['min_interdrone_distance_m']):.2f} m "
                "| – | – | – | – | – | not checked (the check is drone–obstacle) |"
            )
    return rows


def superseded_contacts_table() -> list[str]:
    lines = ["| configuration | " + _CONTACT_HEADER, "|---|---|---|---|---|---|---|---|---|"]
    rels = []
    for label, folder in SUPERSEDED:
        rel = f"expert/design/{folder}/collisions.json"
        rels.append(rel)
        contacts = sorted(load(rel)["contacts"], key=lambda c: (c["scenario"] == "hard", c["seed"]))
        for c in contacts:
            lines.append(f"| {label} | " + " | ".join(_contact_cells(c)) + " |")
        lines += _drone_drone_rows(label, folder, {int(c["seed"]) for c in contacts})
    lines += ["", _caption(*rels)[:-2] + "; the drone–drone rows from the folders' `hard_pso-mpc.csv`.*"]
    return lines


LEGACY = "expert/design/pso-mpc-legacy/collisions.json"
# The thresholds of scripts/hard_study.py's _cause.
LATE_WARNING_S, FAST_CLOSING_MPS, ESTIMATE_OFF_M = 1.5, 18, 0.8


def _legacy_contacts() -> dict[str, list[dict[str, Any]]]:
    contacts = load(LEGACY)["contacts"]
    return {sc: [c for c in contacts if c["scenario"] == sc] for sc in ("random", "hard")}


def legacy_circumstances_table() -> list[str]:
    by = _legacy_contacts()

    def count(pred: Callable[[dict[str, Any]], bool]) -> list[str]:
        return [str(sum(1 for c in cs if pred(c))) for cs in by.values()]

    def split(key: str, values: tuple[Any, ...]) -> list[str]:
        return [" / ".join(str(sum(1 for c in cs if c[key] == v)) for v in values) for cs in by.values()]

    def medians(cs: list[dict[str, Any]]) -> str:
        w = statistics.median(c["warning_s"] for c in cs if c["warning_s"] is not None)
        v = statistics.median(c["obstacle_speed_mps"] for c in cs)
        d = statistics.median(c["min_distance_m"] for c in cs)
        return f"{w:.1f} s, {v:.1f} m/s, {d:.2f} m"

    rows = (
        (
            f"warning < {LATE_WARNING_S} s (contact time − the obstacle's conflict-zone entry)",
            count(lambda c: c["warning_s"] is not None and c["warning_s"] < LATE_WARNING_S),
        ),
        (f"closing speed > {FAST_CLOSING_MPS} m/s", count(lambda c: c["closing_speed_mps"] > FAST_CLOSING_MPS)),
        (
            f"obstacle estimate off by > {ESTIMATE_OFF_M} m at the contact",
            count(lambda c: c["estimate_error_m"] > ESTIMATE_OFF_M),
        ),
        ("≥ 2 obstacles in the conflict zone (convergence)", count(lambda c: len(c["obstacles_in_zone"]) >= 2)),
        (
            "obstacle motion: constant velocity / turn / random acceleration",
            split("obstacle_motion", ("constant_velocity", "constant_turn", "random_accel")),
        ),
        ("subgroup hit: front / middle / rear", split("group", (0, 1, 2))),
        ("median warning, obstacle speed, contact distance", [medians(cs) for cs in by.values()]),
    )
    lines = [
        "| | " + " | ".join(f"`{sc}` ({len(cs)} contacts)" for sc, cs in by.items()) + " |",
        "|---|---|---|",
    ]
    lines += [f"| {label} | " + " | ".join(cells) + " |" for label, cells in rows]
    lines += ["", _caption(LEGACY)]
    return lines


def legacy_avoidability_table() -> list[str]:
    by = _legacy_contacts()

    def episodes(cs: list[dict[str, Any]]) -> str:
        per: dict[int, list[bool]] = {}
        for c in cs:
            per.setdefault(int(c["seed"]), []).append(bool(c["avoidable_from_trigger"]))
        return f"{sum(all(v) for v in per.values())} / {len(per)}"

    rows = (
        (
            "contacts avoidable from the obstacle's conflict-zone entry (the drone's recorded state then)",
            [f"{sum(bool(c['avoidable_from_trigger']) for c in cs)} / {len(cs)}" for cs in by.values()],
        ),
        (
            "avoidable only from the episode start (foresight: no plan found from the zone entry)",
            [
                str(sum(1 for c in cs if not c["avoidable_from_trigger"] and c["avoidable_from_start"]))
                for cs in by.values()
            ],
        ),
        ("no escape found at all", [str(sum(1 for c in cs if not c["avoidable_from_start"])) for cs in by.values()]),
        ("episodes: every contact avoidable from the zone entry", [episodes(cs) for cs in by.values()]),
    )
    lines = ["| offline check | " + " | ".join(f"`{sc}`" for sc in by) + " |", "|---|---|---|"]
    lines += [f"| {label} | " + " | ".join(cells) + " |" for label, cells in rows]
    lines += ["", _caption(LEGACY)]
    return lines


# --- The reward study ---------------------------------------------------------------------------

REWARD = "learned/reward_study/validation.json"
CHOSEN_FLAGS = ["--reward", "obstacle_margin_m=3"]
FLAG_NOTES = {"--critic state": " (MAPPO-style)"}
# The adaptive expert on the same validation seeds, for reference.
REWARD_EXPERT = "learned/reward_study/eval_pso-mpc_random_100ep_seed2000000.json"


def reward_table() -> list[str]:
    runs = load_list(REWARD)
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(tuple(r["flags"]), []).append(r)
    lines = [
        "| variant (on top of the default reward and PPO settings) | training seeds | collision rate "
        "| formation RMS (m) | min obstacle distance, continuous (m) |",
        "|---|---|---|---|---|",
    ]
    for flags, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["training_seed"])
        chosen = list(flags) == CHOSEN_FLAGS
        if flags:
            text = " ".join(flags)
            label = _bold(f"`{text}`", chosen) + FLAG_NOTES.get(text, "")
        else:
            m = re.search(r"\((\w+)\)", rs[0]["variant"])
            label = f"default (the committed `{m[1]}`)" if m else "default"
        if chosen:
            for r in rs:  # the chosen recipe's models keep their validation next to them
                v = load(f"learned/ppo_margin3_s{r['training_seed']}/validation_ppo_margin3.json")
                if v["collision_rate"] != r["collision_rate"] or v["formation_rms_m"]["mean"] != r["formation_rms_m"]:
                    raise SystemExit(f"{REWARD}: seed {r['training_seed']} differs from its validation file")
        seeds = ", ".join(str(r["training_seed"]) for r in rs)
        lines.append(
            f"| {label} | {seeds} | {_bold(_per_seed(rs, 'collision_rate'), chosen)} "
            f"| {_per_seed(rs, 'formation_rms_m')} | {_per_seed(rs, 'min_obstacle_distance_continuous_m')} |"
        )
    seeds = runs[0]["validation_seeds"]
    lines.append(
        _validation_expert_row(REWARD_EXPERT, seeds, "the adaptive expert `pso-mpc` (for reference, no training) | –")
    )
    lines += ["", _caption(REWARD, REWARD_EXPERT)]
    return lines


# (row label, file name in learned/ppo_margin3_sS/ with {s} for the training seed).
HELDOUT = (
    ("`random`, held-out (1,000 per seed)", "eval_ppo_margin3_s{s}_random_1000ep_seed1000000.json"),
    ("`random`, held-out, shielded (1,000 per seed)", "eval_ppo_margin3_s{s}_shielded_random_1000ep_seed1000000.json"),
    ("`hard`, held-out, never trained on (1,000 per seed)", "eval_ppo_margin3_s{s}_hard_1000ep_seed1000000.json"),
    ("`hard`, held-out, shielded (1,000 per seed)", "eval_ppo_margin3_s{s}_shielded_hard_1000ep_seed1000000.json"),
)
HELDOUT_SEEDS = (0, 1, 2)


def reward_heldout_table() -> list[str]:
    n = len(HELDOUT_SEEDS)
    lines = [
        f"| | collision rate ({n} seeds, mean ± 95 % t) | per seed | formation RMS (m), mean ± 95 % t "
        "| min obstacle distance, continuous (m), mean ± 95 % t |",
        "|---|---|---|---|---|",
    ]
    for i, (label, name) in enumerate(HELDOUT):
        paths = [str(RESULTS / f"learned/ppo_margin3_s{s}" / name.format(s=s)) for s in HELDOUT_SEEDS]
        a = aggregate(label, paths)
        per = " / ".join(f"{v:.2f}" for v in a["collision_rate"]["per_run"])
        lines.append(
            f"| {label} | {_bold(cell(a['collision_rate'], '{:.3f}'), i == 0)} | {per} "
            f"| {cell(a['formation_rms_m'], '{:.2f}')} | {cell(a['min_obstacle_distance_continuous_m'], '{:.2f}')} |"
        )
    lines += ["", _caption(*(f"learned/ppo_margin3_s{s}/" for s in HELDOUT_SEEDS))]
    return lines


# --- The recipe screen (validation seeds 2,000,000–2,000,199) -----------------------------------

RECIPE = "learned/recipe_study/validation.json"
RECIPE_EXPERT = "learned/recipe_study/eval_pso-mpc_random_200ep_seed2000000.json"


def recipe_table() -> list[str]:
    runs = load_list(RECIPE)
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        if list(r["validation_seeds"]) != list(runs[0]["validation_seeds"]):
            raise SystemExit(f"{RECIPE}: {r['variant']} seed {r['training_seed']} on other validation seeds")
        groups.setdefault(r["variant"], []).append(r)
    lines = [
        "| variant | flags | training seeds | collision rate per seed | mean | formation RMS (m) per seed "
        "| min obstacle distance, continuous (m) per seed |",
        "|---|---|---|---|---|---|---|",
    ]
    for variant, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["training_seed"])
        flags = " ".join(rs[0]["flags"])
        seeds = ", ".join(str(r["training_seed"]) for r in rs)
        mean = statistics.fmean(r["collision_rate"] for r in rs)
        lines.append(
            f"| {variant} | `{flags}` | {seeds} | {_per_seed(rs, 'collision_rate', '{:.3f}')} | {mean:.3f} "
            f"| {_per_seed(rs, 'formation_rms_m')} | {_per_seed(rs, 'min_obstacle_distance_continuous_m')} |"
        )
    lead = "the adaptive expert `pso-mpc` (for reference) | – | –"
    lines.append(_validation_expert_row(RECIPE_EXPERT, runs[0]["validation_seeds"], lead, "{:.3f}", " – |"))
    lines += ["", _caption(RECIPE, RECIPE_EXPERT)]
    return lines


# --- The quadrotor expert's tuning --------------------------------------------------------------

QUADROTOR = "quadrotor/tuning.json"
# (quadrotor_lag_s, quadrotor_r) chosen: the ExpertConfig defaults; R = 0.1 is the point mass's r.
QUADROTOR_CHOSEN = (0.15, 1.0)
POINT_MASS_R = 0.1


def quadrotor_tuning_table() -> list[str]:
    rows = load_list(QUADROTOR)
    by: dict[tuple[float, float], dict[str, dict[str, Any]]] = {}
    first: dict[str, int] = {}
    for r in rows:
        by.setdefault((r["quadrotor_lag_s"], r["quadrotor_r"]), {})[r["set"]] = r
        first[r["set"]] = int(r["seeds"][0])
    lines = [
        f"| τ (s) | R | choose ({first['choose']:,}+) | check ({first['check']:,}+) | formation RMS, choose (m) |",
        "|---|---|---|---|---|",
    ]
    for (lag, r), sets in by.items():
        b = (lag, r) == QUADROTOR_CHOSEN
        rr = f"{r:.1f}" + (" (the point mass's)" if r == POINT_MASS_R else "")
        cells = [
            f"{lag:.2f}" if lag else "0",
            rr,
            str(sets["choose"]["colliding_episodes"]),
            str(sets["check"]["colliding_episodes"]),
            f"{sets['choose']['formation_rms_m']:.2f}",
        ]
        lines.append("| " + " | ".join(_bold(c, b) for c in cells) + " |")
    lines += ["", _caption(QUADROTOR)]
    return lines


TABLES: dict[str, Callable[[], list[str]]] = {
    "expert-tuning-settling": settling_table,
    "expert-tuning-coasting": coasting_table,
    "expert-contacts": contacts_table,
    "expert-contacts-superseded": superseded_contacts_table,
    "expert-legacy-circumstances": legacy_circumstances_table,
    "expert-legacy-avoidability": legacy_avoidability_table,
    "reward-study": reward_table,
    "reward-study-heldout": reward_heldout_table,
    "recipe-study": recipe_table,
    "quadrotor-tuning": quadrotor_tuning_table,
}
