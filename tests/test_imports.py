"""The core package stays light: importing swarm_env (envs, expert, shield) must not pull in the
RL stack (torch, stable-baselines3, ray), which are optional extras."""

import subprocess
import sys


def test_import_swarm_env_does_not_import_torch_or_sb3():
    code = (
        "import sys, swarm_env, swarm_env.shield, swarm_env.expert, swarm_env.evaluate, swarm_env.protocol, "
        "swarm_env.integrations.rllib_policy;"
        "print(sorted(m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
