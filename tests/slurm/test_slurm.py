"""Sweeps on a real Slurm: a single-node cluster (slurmctld and slurmd on 127.0.0.1, munge for
authentication) started from a slurm.conf this test writes, running scripts/slurm/submit.sh.

The merged cases.csv of a sharded array must be byte-identical to a one-process run of the same
sweep, and a failed shard must keep the merge from running. Needs root and Debian's slurm-wlm and
munge (scripts/test.sh installs them)."""
import json
import os
import shutil
import socket
import subprocess
import time

import pytest

SWEEP = "scenarios/sweeps/template_mismatch.toml"
TOOLS = ("slurmctld", "slurmd", "munged", "munge", "sbatch", "squeue", "sinfo")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_munge():
    """munged as the munge user, unless one already answers."""
    if subprocess.run(["munge", "-n"], capture_output=True).returncode == 0:
        return
    os.makedirs("/run/munge", exist_ok=True)
    shutil.chown("/run/munge", "munge", "munge")
    subprocess.run(["runuser", "-u", "munge", "--", shutil.which("munged")], check=True)
    for _ in range(50):
        if subprocess.run(["munge", "-n"], capture_output=True).returncode == 0:
            return
        time.sleep(0.1)
    pytest.fail("munged started but does not answer `munge -n`")


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        pytest.fail(f"not on PATH: {', '.join(missing)}; install Debian's slurm-wlm and munge")
    if os.geteuid() != 0:
        pytest.fail("the Slurm test starts slurmctld and slurmd, which needs root")
    start_munge()
    d = tmp_path_factory.mktemp("slurm")
    for sub in ("state", "spool"):
        (d / sub).mkdir()
    host = socket.gethostname().split(".")[0]
    conf = d / "slurm.conf"
    conf.write_text(
        f"""ClusterName=robossis-test
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/slurmctld.log
SlurmdLogFile={d}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
"""
    )
    env = dict(os.environ, SLURM_CONF=str(conf))
    daemons = [
        subprocess.Popen(["slurmctld", "-D", "-f", str(conf)], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        subprocess.Popen(["slurmd", "-D", "-f", str(conf), "-N", host], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    ]
    try:
        state = ""
        for _ in range(300):
            out = subprocess.run(["sinfo", "-h", "-o", "%T"], env=env, capture_output=True, text=True)
            state = out.stdout.strip()
            if state == "idle":
                break
            time.sleep(0.2)
        else:
            logs = "".join((d / f).read_text()[-2000:] for f in ("slurmctld.log", "slurmd.log")
                           if (d / f).exists())
            pytest.fail(f"the node is {state!r}, not idle, after 60 s:\n{logs}")
        yield env
    finally:
        for p in daemons:
            p.terminate()
        for p in daemons:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def submit(root, env, out, shards, robossis):
    run = subprocess.run(
        ["bash", str(root / "scripts" / "slurm" / "submit.sh"), SWEEP, str(out), str(shards)],
        cwd=root, env=dict(env, ROBOSSIS=str(robossis)), capture_output=True, text=True, check=True,
    )
    words = run.stdout.split()
    return words[words.index("array") + 1], words[words.index("merge") + 1]


def wait_for(env, jobs, timeout_s=600):
    """Until none of the jobs is pending or running."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = subprocess.run(["squeue", "-h", "-j", ",".join(jobs), "-o", "%i %T"], env=env,
                             capture_output=True, text=True)
        if out.returncode == 0 and not out.stdout.strip():
            return
        time.sleep(0.5)
    pytest.fail(f"jobs {jobs} still queued after {timeout_s} s")


def test_a_sharded_array_merges_byte_identical_to_one_process(slurm, root, robossis_bin, tmp_path):
    array, merge = submit(root, slurm, tmp_path / "cluster", 3, robossis_bin)
    wait_for(slurm, [array, merge])
    logs = tmp_path / "cluster" / "logs"
    for k in (1, 2, 3):
        log = (logs / f"sweep-{array}_{k}.out").read_text()
        assert f"(shard {k}/3 of" in log, log
    merged = tmp_path / "cluster" / "cases.csv"
    assert merged.exists(), (logs / f"merge-{merge}.out").read_text()
    assert "merged 3 shards" in (logs / f"merge-{merge}.out").read_text()

    subprocess.run([str(robossis_bin), "sweep", SWEEP, "--quiet", "--threads", "1",
                    "--out", str(tmp_path / "one")], cwd=root, check=True, capture_output=True)
    one = (tmp_path / "one" / "cases.csv").read_bytes()
    assert merged.read_bytes() == one
    # Every case of the sweep is a row, below the header.
    total = json.loads((tmp_path / "one" / "sweep.json").read_text())["cases_total"]
    assert len(one.splitlines()) == total + 1


def test_a_failed_shard_keeps_the_merge_from_running(slurm, root, tmp_path):
    array, merge = submit(root, slurm, tmp_path / "cluster", 2, shutil.which("false"))
    wait_for(slurm, [array, merge])
    assert not (tmp_path / "cluster" / "cases.csv").exists()
    assert not (tmp_path / "cluster" / "logs" / f"merge-{merge}.out").exists()
