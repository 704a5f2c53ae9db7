"""A sweep through a real SLURM scheduler: the project's ``hydra/launcher=slurm`` on a
single-node cluster started here, logging to a real ``mlflow server``.

The cluster is Debian's ``slurmctld``, ``slurmd`` and ``munged`` run in the foreground as this
test's children, with every config file, key, socket, state and spool folder and log in a
temporary folder of its own, short enough for AF_UNIX socket paths (no systemd, no cgroups, no
accounting). Skipped where those binaries are missing or
the test is not root (slurmd starts jobs as their user), unless ``TACTILEGCN_REQUIRE_SLURM`` is
set (``.ci/run`` sets it, after installing ``slurmctld slurmd slurm-client munge``).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from test_scaling_out import base_env
from test_serving import free_port
from test_tracking_server import start_server, stop_server

SEARCH_PATH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])
BINARIES = (
    *("slurmctld", "slurmd", "sbatch", "srun", "squeue", "sinfo", "scancel"),
    *("munged", "mungekey"),
)
FOUND = {name: shutil.which(name, path=SEARCH_PATH) for name in BINARIES}
MISSING = [name for name, path in FOUND.items() if path is None]
REQUIRED = bool(os.environ.get("TACTILEGCN_REQUIRE_SLURM"))
NOT_ROOT = os.geteuid() != 0
PARTITION = "tactilegcn-test"
NODE_MEMORY_MB = 4096  # what the node offers the jobs (at most what slurmd -C reports)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        bool(MISSING or NOT_ROOT) and not REQUIRED,
        reason=f"no SLURM/munge ({', '.join(MISSING)} missing; Debian: slurmctld slurmd "
        "slurm-client munge)"
        if MISSING
        else "a SLURM cluster needs root here (slurmd starts the jobs as their user)",
    ),
]


@dataclass
class Cluster:
    env: dict  # SLURM_CONF set: what sbatch, squeue and submitit need
    node: str
    logs: Path

    def tails(self) -> str:
        return "\n".join(
            f"--- {log.name} ---\n{log.read_text(errors='replace')[-2000:]}"
            for log in sorted(self.logs.iterdir())
        )

    def queued(self, timeout_s: float) -> str:
        """What squeue still lists after waiting up to timeout_s for the queue to empty."""
        deadline = time.time() + timeout_s
        while True:
            proc = subprocess.run(
                [FOUND["squeue"], "-h"], env=self.env, capture_output=True, text=True, timeout=30
            )
            left = proc.stdout.strip() if proc.returncode == 0 else f"squeue: {proc.stderr}"
            if not left or time.time() > deadline:
                return left
            time.sleep(0.5)


def node_line(node: str) -> str:
    """This host as ``slurmd -C`` reports it, with the node's memory capped for the jobs."""
    reported = subprocess.run(
        [FOUND["slurmd"], "-C"], capture_output=True, text=True, check=True
    ).stdout.splitlines()[0]
    fields = dict(item.split("=", 1) for item in reported.split())
    fields["NodeName"] = node
    fields["RealMemory"] = str(min(int(fields["RealMemory"]), NODE_MEMORY_MB))
    return " ".join(f"{k}={v}" for k, v in fields.items()) + " NodeAddr=127.0.0.1 State=UNKNOWN"


def write_slurm_conf(root: Path, node: str, munge_socket: Path) -> Path:
    ctld_port, slurmd_port = free_port(), free_port()
    lines = [
        "ClusterName=tactilegcn-test",
        f"SlurmctldHost={node}(127.0.0.1)",
        f"SlurmctldPort={ctld_port}",
        f"SlurmdPort={slurmd_port}",
        "SlurmUser=root",
        "SlurmdUser=root",
        "AuthType=auth/munge",
        "CredType=cred/munge",
        f"AuthInfo=socket={munge_socket}",  # our munged, not the system's /run/munge
        f"StateSaveLocation={root / 'state'}",
        f"SlurmdSpoolDir={root / 'spool'}",
        f"SlurmctldPidFile={root / 'slurmctld.pid'}",
        f"SlurmdPidFile={root / 'slurmd.pid'}",
        f"SlurmctldLogFile={root / 'log' / 'slurmctld.log'}",
        f"SlurmdLogFile={root / 'log' / 'slurmd.log'}",
        "SlurmctldDebug=info",
        "SlurmdDebug=info",
        "MailProg=/bin/true",
        "ProctrackType=proctrack/linuxproc",  # no cgroups
        "TaskPlugin=task/none",
        "JobAcctGatherType=jobacct_gather/none",
        "AccountingStorageType=accounting_storage/none",  # so no sacct: submitit says so, once
        "JobCompType=jobcomp/none",
        "MpiDefault=none",
        "SchedulerType=sched/builtin",
        "SelectType=select/cons_tres",
        "SelectTypeParameters=CR_CPU_Memory",  # two 1-CPU jobs share the node
        "ReturnToService=2",
        node_line(node),
        f"PartitionName={PARTITION} Nodes={node} Default=YES MaxTime=INFINITE State=UP",
    ]
    conf = root / "slurm.conf"
    conf.write_text("\n".join(lines) + "\n")
    return conf


def start(name: str, args: list[str], logs: Path, env: dict) -> subprocess.Popen:
    with open(logs / f"{name}.out", "w") as out:
        return subprocess.Popen(
            [FOUND[name], *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL to its process group after 30 s: the daemon goes, whatever it does."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def cluster_processes(conf: Path) -> list[int]:
    """Pids of processes the cluster started (slurmstepd, job scripts, srun): they carry our
    SLURM_CONF, which no other process has."""
    mark = f"SLURM_CONF={conf}".encode() + b"\0"
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if mark in (entry / "environ").read_bytes():
                    pids.append(int(entry.name))
            except OSError:  # gone, or not ours to read
                continue
    return pids


def tear_down(cluster: Cluster | None, procs: list[subprocess.Popen]) -> None:
    """Cancel what is still queued, stop slurmd, slurmctld, munged, then end any job process
    left behind (a slurmstepd whose slurmd went away first waits for it forever)."""
    if cluster is not None and all(p.poll() is None for p in procs):
        # best effort: the daemons go down regardless
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            cmd = [FOUND["scancel"], "--partition", PARTITION]
            subprocess.run(cmd, env=cluster.env, capture_output=True, timeout=30)
            cluster.queued(timeout_s=30)
    for proc in reversed(procs):
        stop(proc)
    if cluster is not None:
        for pid in cluster_processes(Path(cluster.env["SLURM_CONF"])):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                continue


@pytest.fixture
def slurm_cluster():
    """munged, slurmctld and slurmd on this host, one idle node in partition PARTITION."""
    if MISSING or NOT_ROOT:
        pytest.fail(
            "TACTILEGCN_REQUIRE_SLURM is set but "
            + (
                f"{', '.join(MISSING)} not found (apt-get install slurmctld slurmd slurm-client"
                " munge)"
                if MISSING
                else "the test is not root (slurmd must start jobs as their user)"
            )
        )
    # the cluster in a folder of its own right under the temp root: munged's socket and
    # slurmstepd's (spool/<node>_<job>.<step>) must fit AF_UNIX's 108 bytes, which tmp_path's
    # nesting passes under xdist (seen: 116 bytes, the jobs requeued and held, the sweep hung)
    root = Path(tempfile.mkdtemp(prefix="slurm-"))
    logs = root / "log"
    for sub in ("munge", "state", "spool", "log"):
        (root / sub).mkdir(parents=True, mode=0o700)
    munge_socket = root / "munge" / "munge.socket"
    step_socket = root / "spool" / f"{socket.gethostname().split('.')[0]}_4294967295.4294967291"
    for path in (munge_socket, step_socket):
        assert len(str(path)) < 100, f"socket path too long for AF_UNIX: {path}"
    key = root / "munge" / "munge.key"
    subprocess.run([FOUND["mungekey"], "--create", f"--keyfile={key}"], check=True)
    node = socket.gethostname().split(".")[0]
    env = {k: v for k, v in base_env().items() if not k.startswith("SLURM")}
    env["SLURM_CONF"] = str(write_slurm_conf(root, node, munge_socket))
    procs, cluster = [], None
    try:
        # --force: munged wants every folder above its socket executable by all, and pytest's
        # tmp root is 0700; here only root talks to it
        procs.append(
            start(
                "munged",
                [
                    "--foreground",
                    "--force",
                    f"--socket={munge_socket}",
                    f"--key-file={key}",
                    f"--pid-file={root / 'munge' / 'munged.pid'}",
                    f"--seed-file={root / 'munge' / 'munged.seed'}",
                    f"--log-file={logs / 'munged.log'}",
                ],
                logs,
                env,
            )
        )
        cluster = Cluster(env=env, node=node, logs=logs)
        deadline = time.time() + 30
        while not munge_socket.exists():
            if procs[0].poll() is not None or time.time() > deadline:
                pytest.fail(f"munged did not create {munge_socket} in 30 s\n{cluster.tails()}")
            time.sleep(0.2)
        procs.append(start("slurmctld", ["-D", "-i"], logs, env))
        procs.append(start("slurmd", ["-D"], logs, env))
        deadline = time.time() + 60
        while True:
            dead = [p.args[0] for p in procs if p.poll() is not None]
            state = subprocess.run(
                [FOUND["sinfo"], "-h", "-n", node, "-o", "%T"],
                env=env,
                capture_output=True,
                text=True,
                timeout=30,
            ).stdout.strip()
            if state == "idle":
                break
            if dead or time.time() > deadline:
                pytest.fail(
                    f"SLURM node {node} not idle in 60 s (sinfo: {state or 'no answer'};"
                    f" exited: {dead or 'none'})\n{cluster.tails()}"
                )
            time.sleep(0.5)
        yield cluster
    finally:
        tear_down(cluster, procs)
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def server_uri(tmp_path):
    """A real ``mlflow server`` on 127.0.0.1 (the helper of tests/test_tracking_server.py)."""
    folder = tmp_path / "mlflow-server"
    folder.mkdir()
    proc, uri = start_server(folder, env=base_env())
    yield uri
    stop_server(proc)


def _text(output: bytes | str | None) -> str:
    return output.decode(errors="replace") if isinstance(output, bytes) else output or ""


def _job_logs(sweep_dir: Path) -> str:
    """The tails of submitit's logs of each job (multirun/.submitit/<job>/<job>_0_log.*)."""
    logs = sorted((sweep_dir / ".submitit").glob("*/*_log.*"))
    return "\n".join(f"--- {p.name} ---\n{p.read_text(errors='replace')[-1500:]}" for p in logs)


def test_sweep_through_slurm(repo_root, graph_root, tmp_path, slurm_cluster, server_uri):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from mlflow import MlflowClient

    cmd = [
        sys.executable,
        str(repo_root / "train.py"),
        "-m",
        "hydra/launcher=slurm",
        f"hydra.launcher.partition={PARTITION}",
        "hydra.launcher.gpus_per_node=0",
        "hydra.launcher.cpus_per_task=1",
        "hydra.launcher.mem_gb=1",
        "hydra.launcher.timeout_min=10",
        "train=ci",
        "train.epochs=1",
        "train.threads=1",
        "model.depth=1,2",
        f"graph.root={graph_root}",
        "tracking=server",
        f"tracking.uri={server_uri}",
    ]  # hydra.sweep.dir stays the project's (multirun, relative to the submitting folder)
    try:
        proc = subprocess.run(
            cmd, cwd=tmp_path, env=slurm_cluster.env, capture_output=True, text=True, timeout=600
        )
    except subprocess.TimeoutExpired as exc:  # once seen in CI: what each side was doing
        raise AssertionError(
            f"train.py through SLURM did not end in 600 s; squeue: "
            f"{slurm_cluster.queued(timeout_s=0) or 'empty'}\n{_text(exc.stdout)[-3000:]}\n"
            f"{_text(exc.stderr)[-5000:]}\n{_job_logs(tmp_path / 'multirun')}\n"
            f"{slurm_cluster.tails()}"
        ) from None
    assert proc.returncode == 0, (
        f"train.py failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}\n{slurm_cluster.tails()}"
    )

    # the server has one FINISHED parent and both configurations FINISHED under it
    client = MlflowClient(server_uri)
    experiment = client.get_experiment_by_name("tactilegcn")
    runs = client.search_runs([experiment.experiment_id])
    parents = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("tactilegcn.kind") == "configuration"]
    assert len(parents) == 1 and len(children) == 2
    parent_id = parents[0].info.run_id
    assert parents[0].info.status == "FINISHED"
    assert [r.info.status for r in children] == ["FINISHED", "FINISHED"]
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent_id}
    assert {int(r.data.metrics["model.depth"]) for r in children} == {1, 2}

    # the jobs went through SLURM: one array of two, submitted with the project's launcher
    sweep_dir = tmp_path / "multirun"
    assert "hydra/launcher: slurm" in (sweep_dir / "multirun.yaml").read_text()
    submitit = sweep_dir / ".submitit"
    scripts = list(submitit.glob("*/*_submission.sh"))
    assert len(scripts) == 1, sorted(p.name for p in submitit.iterdir())
    array_id = scripts[0].parent.name
    script = scripts[0].read_text()
    for option in ("--array=0-1", f"--partition={PARTITION}", "--gpus-per-node=0", "--mem=1GB"):
        assert f"#SBATCH {option}" in script, script
    # submitit returns once a job's result is written; the job step ends a moment later
    left = slurm_cluster.queued(timeout_s=60)
    assert not left, f"jobs still queued 60 s after the sweep:\n{left}\n{slurm_cluster.tails()}"
    ctld_log = (slurm_cluster.logs / "slurmctld.log").read_text()
    names, ran = {r.info.run_name for r in children}, set()
    for task in (0, 1):
        job = f"{array_id}_{task}"
        assert re.search(rf"Allocate JobId={job}\(\d+\) NodeList={slurm_cluster.node}", ctld_log)
        assert re.search(rf"_job_complete: JobId={job}\(\d+\) WEXITSTATUS 0", ctld_log)
        # SLURM's and submitit's logs of the job: submitit/<array>_<task>/<array>_<task>_0_log.*
        out = (submitit / job / f"{job}_0_log.out").read_text()
        assert f"JobEnvironment(job_id={job}," in out
        assert "Job completed successfully" in out
        assert (submitit / job / f"{job}_0_log.err").exists()
        ran |= {name for name in names if f"{name}: val/acc_best_epoch" in out}
    assert ran == names, "each configuration's run named in one job's log"
    # Hydra's logs: multirun/<job number>/
    for number in ("0", "1"):
        assert (sweep_dir / number / "train.log").read_text().strip()
        assert (sweep_dir / number / ".hydra" / "config.yaml").exists()
