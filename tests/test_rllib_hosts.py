"""The Ray cluster as a second machine sees it: a head and a worker on two hosts of their own —
Linux network namespaces on this machine, joined by a veth pair, with the test's own addresses
(10.213.0.1 and 10.213.0.2) and a HOME each, so each has its own ``~/.ray/auth_token`` — set up
as README's "Training on a cluster" says: the token generated on the head and copied to the
worker, the worker joining the head's address, the driver (``train_rllib.py --address``) on
the head holding the token.

Checked: the worker joins with the token and shared-policy PPO samples on both hosts; a
worker with another cluster's token, with none, or sending none is refused and the cluster
goes on with its two nodes; a driver without the token, or with another, is refused within
seconds with a clear error. Everything runs inside the two namespaces (nothing outside them is
addressed) and is bounded in time; the namespaces and every process in them are removed at the
end, also on failure.

Making namespaces needs root and iproute2 (``ip netns``): elsewhere the module is skipped with
the reason — unless SWARM_ENV_REQUIRE_ALL=1 (scripts/test.sh, so CI runs as root), where that
fails. Like tests/test_rllib.py it needs Ray RLlib (scripts/test.sh's second venv).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from _ray_cluster import Node, generate_token, ray_env, wait_for
from _support import require_rllib

require_rllib("ray")
require_rllib("ray.rllib")
require_rllib("torch")

ROOT = Path(__file__).resolve().parents[1]
# iproute2's `ip`: /usr/sbin is not on every PATH (CI's stock PATH has no sbin).
IP = shutil.which("ip") or shutil.which("ip", path="/usr/sbin:/sbin")
HEAD_IP, WORKER_IP = "10.213.0.1", "10.213.0.2"
PORT = 6379  # Ray's default, as in the README: each namespace has its own ports
ADDRESS = f"{HEAD_IP}:{PORT}"
# Lists the nodes the head's GCS knows (alive or not), as JSON, from a driver holding the token.
PROBE = f"""
import json, ray
ray.init(address={ADDRESS!r}, log_to_driver=False)
print("NODES " + json.dumps([
    {{"ip": n["NodeManagerAddress"], "alive": n["Alive"], "resources": n["Resources"]}} for n in ray.nodes()
]))
"""


def _ip(*args: str) -> None:
    out = subprocess.run([str(IP), *args], capture_output=True, text=True, timeout=30)
    if out.returncode != 0:
        raise OSError(f"`ip {' '.join(args)}` failed: {out.stderr.strip()}")


def _netns_pids(ns: str) -> list[int]:
    out = subprocess.run([str(IP), "netns", "pids", ns], capture_output=True, text=True, timeout=30)
    return [int(p) for p in out.stdout.split()] if out.returncode == 0 else []


class Hosts:
    """Two network namespaces joined by a veth pair: "head" (10.213.0.1/24) and "worker"
    (10.213.0.2/24), loopback up in each. The veth pair is created inside them, so nothing is
    added to this machine's own network."""

    def __init__(self) -> None:
        tag = f"{os.getpid()}"
        self.ns = {"head": f"swarm-h{tag}", "worker": f"swarm-w{tag}"}
        self.made: list[str] = []
        try:
            for ns in self.ns.values():
                _ip("netns", "add", ns)
                self.made.append(ns)
            h, w = self.ns["head"], self.ns["worker"]
            _ip("-n", h, "link", "add", "veth-h", "type", "veth", "peer", "name", "veth-w", "netns", w)
            for ns, dev, ip in ((h, "veth-h", HEAD_IP), (w, "veth-w", WORKER_IP)):
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "addr", "add", f"{ip}/24", "dev", dev)
                _ip("-n", ns, "link", "set", dev, "up")
        except BaseException:
            self.remove()
            raise

    def run_in(self, host: str) -> list[str]:
        return [str(IP), "netns", "exec", self.ns[host]]

    def remove(self) -> None:
        """Kills whatever still runs in the namespaces (all started here), then deletes them
        (and with them the veth pair)."""
        for ns in self.made:
            for pid in _netns_pids(ns):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 10
        while any(_netns_pids(ns) for ns in self.made) and time.monotonic() < deadline:
            time.sleep(0.2)
        for ns in reversed(self.made):
            subprocess.run([str(IP), "netns", "del", ns], capture_output=True, timeout=30)
        self.made.clear()


def _make_hosts() -> Hosts:
    try:
        if IP is None:
            raise OSError("iproute2's `ip` is not on PATH, nor in /usr/sbin or /sbin")
        return Hosts()
    except OSError as e:
        reason = f"cannot make network namespaces for the two-host cluster test (needs root and iproute2): {e}"
        if os.environ.get("SWARM_ENV_REQUIRE_ALL") == "1":
            pytest.fail(reason)
        pytest.skip(reason)


@pytest.fixture(scope="module")
def cluster():
    """The head (in "head") and one worker (in "worker") joined with the head's token, a
    ``swarm_runner`` slot each; the token lives in each host's ~/.ray/auth_token. Also a HOME
    for the driver without a token file (it gets the token through RAY_AUTH_TOKEN, the other
    way the README gives)."""
    hosts = _make_hosts()
    tmp = Path(tempfile.mkdtemp(prefix="r2h", dir="/tmp"))  # short: Ray's socket paths are limited
    homes = {name: tmp / name for name in ("head", "worker", "driver", "other", "none")}
    for home in homes.values():
        home.mkdir()
    nodes: list[Node] = []
    try:
        token = generate_token(homes["head"], hosts.run_in("head"))
        # "Copy the token to each worker": the file, as the README has it (mode 600).
        (homes["worker"] / ".ray").mkdir(mode=0o700)
        (homes["worker"] / ".ray" / "auth_token").write_text(token)
        (homes["worker"] / ".ray" / "auth_token").chmod(0o600)
        other = generate_token(homes["other"])  # another cluster's token
        assert other != token
        nodes.append(
            Node(
                [
                    "--head",
                    f"--node-ip-address={HEAD_IP}",
                    f"--port={PORT}",
                    f"--temp-dir={tmp / 'rt-head'}",
                    "--num-cpus=1",
                    '--resources={"swarm_runner": 1, "swarm_head": 1}',
                    "--include-dashboard=false",
                    "--object-store-memory=200000000",
                ],
                tmp / "head.log",
                ray_env(homes["head"]),
                hosts.run_in("head"),
            )
        )

        def head_up():
            if nodes[0].proc.poll() is not None:
                pytest.fail("the head node exited:\n" + (tmp / "head.log").read_text())
            return "Ray runtime started" in (tmp / "head.log").read_text()

        wait_for(head_up, 90, "the head node")
        nodes.append(
            Node(
                [
                    f"--address={ADDRESS}",
                    f"--node-ip-address={WORKER_IP}",
                    f"--temp-dir={tmp / 'rt-worker'}",
                    "--num-cpus=1",
                    '--resources={"swarm_runner": 1, "swarm_worker": 1}',
                    "--object-store-memory=200000000",
                ],
                tmp / "worker.log",
                ray_env(homes["worker"]),
                hosts.run_in("worker"),
            )
        )
        c = {"hosts": hosts, "tmp": tmp, "homes": homes, "token": token, "other": other, "nodes": nodes}

        def started():
            if nodes[1].proc.poll() is not None:
                pytest.fail("the worker node exited:\n" + (tmp / "worker.log").read_text())
            return "Ray runtime started" in (tmp / "worker.log").read_text()

        wait_for(started, 90, "the worker node")
        wait_for(lambda: sum(n["alive"] for n in _nodes(c)) == 2, 60, "the worker node to join")
        yield c
    finally:
        for node in nodes:  # both at once, 5 s to stop; then whatever runs in the namespaces is killed
            node.kill(signal.SIGTERM)
        deadline = time.monotonic() + 5
        for node in nodes:
            with contextlib.suppress(subprocess.TimeoutExpired):
                node.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        for node in nodes:
            node.kill(signal.SIGKILL)
        hosts.remove()
        for node in nodes:
            with contextlib.suppress(subprocess.TimeoutExpired):
                node.proc.wait(timeout=10)
        shutil.rmtree(tmp, ignore_errors=True)


def _driver_env(c: dict, token: str | None) -> dict[str, str]:
    return ray_env(c["homes"]["driver"], **({"RAY_AUTH_TOKEN": token} if token else {}))


def _nodes(c: dict) -> list[dict]:
    """The nodes the head knows, from a driver on the head with the token."""
    out = subprocess.run(
        [*c["hosts"].run_in("head"), sys.executable, "-c", PROBE],
        env=_driver_env(c, c["token"]),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return json.loads(out.stdout.split("NODES ", 1)[1])


def _train(c: dict, token: str | None, out: Path, timeout: float, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            *c["hosts"].run_in("head"),
            sys.executable,
            str(ROOT / "baselines/train_rllib.py"),
            "--address",
            ADDRESS,
            "--out",
            str(out),
            "--no-progress",
            *extra,
        ],
        env=_driver_env(c, token),
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.mark.parametrize(
    "case",
    [
        "another cluster's token",
        "no token",
        "no token sent (RAY_AUTH_MODE=disabled)",
    ],
)
def test_a_worker_without_the_clusters_token_is_refused_and_the_cluster_goes_on(cluster, case, tmp_path):
    """The first two are refused by the head (``InvalidAuthToken``) or by Ray on the worker
    before it asks (no token to send); the third sends its requests without a token, as an
    older or misconfigured Ray would, and the head refuses them: no node joins without the
    token."""
    home = {
        "another cluster's token": cluster["homes"]["other"],
        "no token": cluster["homes"]["none"],
        "no token sent (RAY_AUTH_MODE=disabled)": cluster["homes"]["none"],
    }[case]
    extra = {"RAY_AUTH_MODE": "disabled"} if "disabled" in case else {}
    log = tmp_path / "refused.log"
    node = Node(
        [
            f"--address={ADDRESS}",
            f"--node-ip-address={WORKER_IP}",
            f"--temp-dir={tempfile.mkdtemp(prefix='rt-', dir=cluster['tmp'])}",
            "--num-cpus=1",
            '--resources={"swarm_runner": 1}',
            "--object-store-memory=100000000",
        ],
        log,
        ray_env(home, **extra),
        cluster["hosts"].run_in("worker"),
    )
    try:
        rc = node.proc.wait(timeout=60)  # a joined node blocks here: the timeout fails the test
    except subprocess.TimeoutExpired:
        pytest.fail(f"a worker with {case} was not refused within 60 s:\n{log.read_text()}")
    finally:
        node.stop()
    text = log.read_text()
    assert rc != 0, text
    assert "ray.exceptions.AuthenticationError" in text, text
    if case == "no token":
        assert "Token authentication is enabled on this client, but it has no token" in text, text
    else:
        assert "InvalidAuthToken: Authentication token is missing or incorrect" in text, text
    # The cluster goes on: its two nodes alive, and no other node ever registered.
    nodes = _nodes(cluster)
    assert sorted((n["ip"], n["alive"]) for n in nodes) == [(HEAD_IP, True), (WORKER_IP, True)], nodes


@pytest.mark.parametrize("token", ["none", "another cluster's"])
def test_a_driver_without_the_token_is_refused_with_a_clear_error(cluster, token, tmp_path):
    t0 = time.monotonic()
    out = _train(cluster, None if token == "none" else cluster["other"], tmp_path / "run", 90)
    assert out.returncode == 2, out.stdout + out.stderr
    err = out.stderr
    if token == "none":
        want = f"the Ray cluster at --address {ADDRESS} needs its authentication token and there is none here"
        assert want in err and str(cluster["homes"]["driver"] / ".ray" / "auth_token") in err, err
    else:
        want = (
            f"the Ray cluster at --address {ADDRESS} refused the authentication token from the variable RAY_AUTH_TOKEN"
        )
        assert want in err, err
    assert "run `ray get-auth-token` on the head node" in err, err
    assert "Traceback" not in err, err
    assert time.monotonic() - t0 < 60


def test_ppo_samples_on_both_hosts(cluster, tmp_path):
    """``train_rllib.py --address HEAD:6379`` on the head with the token (RAY_AUTH_TOKEN): one
    PPO iteration with an env runner pinned to each host; both sampled, and the run's record
    names both hosts' addresses."""
    run = tmp_path / "run"
    # (one world per runner, 32 steps of its 12 drones each: 2 × 12 × 32 agent-steps)
    args = ["--env-runners", "2", "--envs-per-runner", "1", "--runner-resource", "swarm_runner"]
    args += ["--train-batch", "768", "--minibatch", "256", "--epochs", "1", "--iterations", "1"]
    args += ["--eval-episodes", "0", "--checkpoint-every", "0"]
    out = _train(cluster, cluster["token"], run, 240, *args)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "iter    1" in out.stdout, log
    meta = json.loads((run / "rllib_train.json").read_text())
    assert meta["ray_cluster"]["nodes"] == 2 and meta["ray_cluster"]["node_ips"] == [HEAD_IP, WORKER_IP], meta
    runners = meta["runners"]
    assert sorted(r["node_ip"] for r in runners) == [HEAD_IP, WORKER_IP], runners
    assert len({r["node_id"] for r in runners}) == 2, runners
    assert all(r["env_steps_sampled"] >= 32 for r in runners), runners
    assert meta["iterations"] == 1 and meta["timesteps"] >= 768, meta
