"""Ray nodes for the cluster tests (tests/test_rllib.py, tests/test_rllib_hosts.py): each node
is a ``ray start --block`` process of its own "machine" — its own HOME, so its own
``~/.ray/auth_token``, and nothing of Ray's authentication settings inherited from the test's
environment."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

RAY_BIN = Path(sys.executable).with_name("ray")


def ray_env(home: Path, **extra: str) -> dict[str, str]:
    """The environment of one machine's Ray process: HOME=home, and none of the test
    environment's RAY_AUTH_* (token, token file, mode) or RAY_ADDRESS."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH_") and k != "RAY_ADDRESS"}
    env.update(HOME=str(home), RAY_USAGE_STATS_ENABLED="0", **extra)
    return env


def generate_token(home: Path, prefix: list[str] | None = None) -> str:
    """``ray get-auth-token --generate`` as the README has it, with HOME=home: writes
    home/.ray/auth_token and prints the token."""
    out = subprocess.run(
        [*(prefix or []), str(RAY_BIN), "get-auth-token", "--generate"],
        env=ray_env(home),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    token = out.stdout.strip()
    assert len(token) >= 32 and (home / ".ray" / "auth_token").read_text().strip() == token
    return token


class Node:
    """One ``ray start --block`` process, in its own session: killing its process group takes
    its raylet and the processes it started down, as a lost machine would. ``prefix`` runs it
    through another command (``ip netns exec NS``)."""

    def __init__(self, args: list[str], log: Path, env: dict[str, str], prefix: list[str] | None = None) -> None:
        self.log = log
        self.proc = subprocess.Popen(
            [*(prefix or []), str(RAY_BIN), "start", "--block", "--disable-usage-stats", *args],
            stdout=log.open("w"),
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )

    def kill(self, sig: int = signal.SIGKILL) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.kill(signal.SIGTERM)
            try:
                self.proc.wait(timeout=8)
            except subprocess.TimeoutExpired:
                pass
        self.kill(signal.SIGKILL)  # whatever of the group is left
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


def wait_for(pred: Callable[[], Any], timeout: float, what: str) -> Any:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.5)
    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")


@contextlib.contextmanager
def driver_token(token: str) -> Iterator[None]:
    """This process as a driver holding ``token`` (RAY_AUTH_TOKEN) for the block. Ray caches a
    process's token at its first use (an earlier ``ray.init()`` loaded or made
    ~/.ray/auth_token), so the cache is reset on the way in and out; Ray's own test helpers do
    the same."""
    from ray._raylet import AuthenticationTokenLoader

    saved = {k: os.environ.pop(k) for k in list(os.environ) if k.startswith("RAY_AUTH_")}
    os.environ["RAY_AUTH_TOKEN"] = token
    AuthenticationTokenLoader.instance().reset_cache()
    try:
        yield
    finally:
        os.environ.pop("RAY_AUTH_TOKEN", None)
        os.environ.update(saved)
        AuthenticationTokenLoader.instance().reset_cache()
