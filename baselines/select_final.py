"""The second stage of validation selection on a finished ``train_ppo.py --select-every`` run.

The screen of ``--select-every`` evaluates every save on ``--select-episodes`` (200)
validation scenarios; at collision rates near 1 % that separates saves by one or two
collisions, and the save that wins it is, on average, luckier there than it is good. This
stage re-evaluates the ``--top`` best saves of the screen on ``--episodes`` *fresh*
validation scenarios (the seeds right after the screen's) and keeps the best there: the same
rule as ``train_ppo.py --select-final-top K --select-final-episodes N``, applied to a run
that has already trained (its saves in ``RUN/validation/``, its screen in the sidecar). The
chosen save becomes ``RUN/NAME.zip`` with a sidecar recording both stages, and is evaluated
once on the held-out scenarios of its training run (``eval_NAME.{json,csv}``).

    python3 baselines/select_final.py --run runs/protocol/ppo_select12_s0 --from ppo_select12 \\
        --name ppo_select12_top4 --top 4 --episodes 1000 --eval-episodes 1000
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import common

from swarm_env import evaluate as ev
from swarm_env.integrations.sb3 import read_sidecar, sidecar_path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, type=Path, help="the output folder of a train_ppo.py --select-every run")
    p.add_argument("--from", dest="source", default="ppo", help="the run's model name (its --name)")
    p.add_argument("--name", required=True, help="name of the re-selected model (written into --run)")
    p.add_argument("--top", type=int, default=4, help="saves of the screen re-evaluated")
    p.add_argument("--episodes", type=int, default=1000, help="fresh validation episodes per re-evaluated save")
    p.add_argument("--eval-episodes", type=int, default=1000, help="held-out episodes of the chosen model (0 = none)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar in the held-out evaluation")
    args = p.parse_args(argv)
    if args.top < 1 or args.episodes < 1 or args.eval_episodes < 0:
        p.error("--top and --episodes must be ≥ 1, --eval-episodes ≥ 0")
    if args.name == args.source:
        p.error("--name must differ from --from (the run's own model stays as it is)")
    source = args.run / f"{args.source}.zip"
    meta = read_sidecar(source)
    screen = meta.get("selection")
    if not source.exists() or not screen:
        raise SystemExit(
            f"{source} is not the model of a train_ppo.py --select-every run (no selection in its sidecar)"
        )
    scenario = common.eval_preset(meta["scenario"])
    final = common.final_selection(
        args.run / "validation",
        screen["points"],
        scenario,
        int(screen["validation_seeds"][1]) + 1,
        args.episodes,
        args.top,
    )
    steps = int(final["chosen_agent_steps"])
    path = args.run / f"{args.name}.zip"
    shutil.copyfile(args.run / "validation" / f"model_{steps}_steps.zip", path)
    meta["selection"] = {**screen, "chosen_agent_steps": steps, "final": final}
    meta["selection_command"] = "python3 baselines/select_final.py " + " ".join(sys.argv[1:] if argv is None else argv)
    sidecar_path(path).write_text(json.dumps(meta, indent=2))
    print(f"saved {path} (the save at {steps} agent-steps)")
    summary: dict = {}
    if args.eval_episodes > 0:
        rows = ev.evaluate(
            f"sb3:{path}",
            scenario,
            episodes=args.eval_episodes,
            seed=int(meta["eval_seeds_first"]),
            progress=not args.no_progress,
        )
        summary = ev.summarize(rows)
        print(ev.format_summary(f"{args.name} (PPO, shared)", summary))
        ev.write_results(rows, summary, args.run, f"eval_{args.name}")
    (args.run / f"{args.name}_train.json").write_text(
        json.dumps({**meta, **({"evaluation": summary} if summary else {})}, indent=2, default=lambda o: None)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
