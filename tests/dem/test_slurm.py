"""`jamrig dem --executor slurm` against a real single-node Slurm (Debian's slurmctld, slurmd and munge) that the
test starts in a temporary folder on its own ports: the jobs run as job arrays, the recording gathers them, and a
second run submits only the jobs that did not finish."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from dem_campaigns import dem_campaign

from jamrig.dem.slurm import SLURM_DIR, STATUS
from jamrig.recording import read_recording

CAMPAIGN = dem_campaign("dem on slurm", (10.0, 60.0), 2)
SEEDS = 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(what: str, ok, timeout_s: float = 60.0) -> None:
    t0 = time.monotonic()
    while not ok():
        if time.monotonic() - t0 > timeout_s:
            raise RuntimeError(f"single-node Slurm: {what} not ready after {timeout_s:g} s")
        time.sleep(0.5)


@pytest.fixture(scope="module")
def slurm_env() -> Iterator[dict[str, str]]:
    """A one-node Slurm cluster: munged, slurmctld and slurmd under a temporary folder; yields the environment
    whose SLURM_CONF points the client commands at it."""
    for tool in ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo"):
        assert shutil.which(tool), f"{tool} missing: .ci/apt-packages.txt installs slurmctld, slurmd and munge"
    root = Path(subprocess.run(["mktemp", "-d", "/tmp/jamrig-slurm-XXXXXX"], capture_output=True, text=True,
                               check=True).stdout.strip())
    for sub in ("spool", "state", "log"):
        (root / sub).mkdir()
    key = root / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o600)
    sock = root / "munge.sock"
    subprocess.run(["munged", "--force", f"--socket={sock}", f"--key-file={key}", f"--log-file={root}/log/munged.log",
                    f"--pid-file={root}/munged.pid", f"--seed-file={root}/munge.seed"], check=True, timeout=30)
    host = socket.gethostname().split(".")[0]
    user = subprocess.run(["id", "-un"], capture_output=True, text=True, check=True).stdout.strip()
    conf = root / "slurm.conf"
    conf.write_text("\n".join([
        "ClusterName=jamrigtest", f"SlurmctldHost={host}", f"SlurmctldPort={_free_port()}",
        f"SlurmdPort={_free_port()}", "AuthType=auth/munge", f"AuthInfo=socket={sock}", "CredType=cred/munge",
        f"SlurmUser={user}", f"SlurmdUser={user}", f"StateSaveLocation={root}/state", f"SlurmdSpoolDir={root}/spool",
        f"SlurmctldPidFile={root}/slurmctld.pid", f"SlurmdPidFile={root}/slurmd.pid",
        f"SlurmctldLogFile={root}/log/slurmctld.log", f"SlurmdLogFile={root}/log/slurmd.log",
        "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none", "MpiDefault=none",
        "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core", "ReturnToService=2",
        "JobAcctGatherType=jobacct_gather/none", "AccountingStorageType=accounting_storage/none",
        "SchedulerType=sched/backfill", f"NodeName={host} CPUs={os.cpu_count() or 1} State=UNKNOWN",
        "PartitionName=ci Nodes=ALL Default=YES MaxTime=INFINITE State=UP", ""]))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    subprocess.run(["slurmctld", "-f", str(conf)], check=True, env=env, timeout=30)
    subprocess.run(["slurmd", "-f", str(conf)], check=True, env=env, timeout=30)
    try:
        def idle() -> bool:
            p = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=env, timeout=30)
            return p.returncode == 0 and p.stdout.strip() == "idle"

        _wait("the node", idle)
        yield env
    finally:
        subprocess.run(["scontrol", "shutdown"], capture_output=True, env=env, timeout=30)
        for pid in ("slurmd.pid", "slurmctld.pid"):
            with contextlib.suppress(FileNotFoundError, ProcessLookupError, ValueError):
                os.kill(int((root / pid).read_text()), 15)
        subprocess.run(["munged", f"--socket={sock}", "--stop"], capture_output=True, timeout=30)
        shutil.rmtree(root, ignore_errors=True)


def _dem(env: dict[str, str], campaign: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "jamrig", "dem", str(campaign), "--out", str(out), "--seeds",
                           str(SEEDS), "--executor", "slurm", "--partition", "ci", "--time-limit", "10:00", *extra],
                          capture_output=True, text=True, env=env, timeout=600)


def _peaks(path: Path) -> dict[tuple[float, int], float]:
    return {(c.setpoint_kpa, c.repeat): c.peak_force_n for c in read_recording(path).complete()}


@pytest.fixture(scope="module")
def first_run(slurm_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("slurm")
    campaign = tmp / "campaign.toml"
    campaign.write_text(CAMPAIGN)
    proc = _dem(slurm_env, campaign, tmp / "dem.h5")
    assert proc.returncode == 0, proc.stderr
    assert "4 cycles" in proc.stderr and "(slurm)" in proc.stderr
    return campaign, tmp / "dem.h5"


def test_the_jobs_run_as_arrays_and_gather_into_one_recording(first_run: tuple[Path, Path]) -> None:
    _, out = first_run
    rec = read_recording(out)
    assert rec.ended == "complete" and rec.attrs["backend"] == "dem"
    peaks = _peaks(out)
    assert sorted(peaks) == [(10.0, 1), (10.0, 2), (60.0, 1), (60.0, 2)]
    assert np.mean([peaks[(60.0, r)] for r in (1, 2)]) > np.mean([peaks[(10.0, r)] for r in (1, 2)])
    jobs = out.with_name(out.name + ".jobs")
    scripts = {p.name: p.read_text() for p in (jobs / SLURM_DIR).glob("*.sbatch")}
    settle = next(t for n, t in scripts.items() if n.endswith("-settle.sbatch"))
    pressure = next(t for n, t in scripts.items() if n.endswith("-pressure.sbatch"))
    assert "#SBATCH --array=1-2" in settle and "#SBATCH --array=1-4" in pressure
    assert "#SBATCH --partition=ci" in pressure and "#SBATCH --time=10:00" in pressure
    assert len(list((jobs / SLURM_DIR).glob("*-pressure_*_*.out"))) == 4  # one Slurm output per array task
    with h5py.File(out, "r") as f:
        dem = f["dem"].attrs
        assert dem["executor"] == "slurm" and len(str(dem["slurm_jobs"]).split(",")) == 2


def test_a_second_run_submits_only_the_unfinished_jobs(slurm_env: dict[str, str], first_run: tuple[Path, Path],
                                                       tmp_path: Path) -> None:
    campaign, out = first_run
    jobs = out.with_name(out.name + ".jobs")
    before = _peaks(out)
    redo = out.with_name("again.h5")
    shutil.copytree(jobs, redo.with_name(redo.name + ".jobs"))
    again_jobs = redo.with_name(redo.name + ".jobs")
    (again_jobs / "seed02" / "p0004" / STATUS).unlink()  # as if that job had been killed
    for p in (again_jobs / SLURM_DIR).iterdir():
        p.unlink()
    proc = _dem(slurm_env, campaign, redo)
    assert proc.returncode == 0, proc.stderr
    assert "1 of 6 jobs to run" in proc.stderr
    submitted = sorted(p.name for p in (again_jobs / SLURM_DIR).glob("*.tasks"))
    assert len(submitted) == 1 and submitted[0].endswith("-pressure.tasks")
    assert (again_jobs / SLURM_DIR / submitted[0]).read_text().split() == ["seed02/p0004"]
    after = _peaks(redo)
    assert sorted(after) == sorted(before)
    for key in [(10.0, 1), (60.0, 1), (10.0, 2)]:
        assert after[key] == before[key]  # finished jobs were gathered as they ran, not run again


def test_bad_slurm_options_are_refused_before_anything_is_submitted(tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text(CAMPAIGN)
    proc = subprocess.run([sys.executable, "-m", "jamrig", "dem", str(tmp_path / "c.toml"), "--out",
                           str(tmp_path / "d.h5"), "--executor", "slurm", "--time-limit", "an hour"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "--time-limit 'an hour'" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "d.h5.jobs").exists()


def test_a_jobs_folder_of_another_campaign_is_refused(slurm_env: dict[str, str], first_run: tuple[Path, Path],
                                                      tmp_path: Path) -> None:
    # the same folder with other physics: its finished jobs must not be gathered as if they were this run's
    campaign, out = first_run
    proc = _dem(slurm_env, campaign, tmp_path / "other.h5", "--jobs-dir", str(out.with_name(out.name + ".jobs")),
                "--effect", "pressure_offset:offset_kpa=5")
    assert proc.returncode != 0 and "holds another job" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "other.h5").exists()


def test_cycles_on_a_reused_bed_run_as_one_array_per_place_in_the_sequence(slurm_env: dict[str, str],
                                                                          tmp_path: Path) -> None:
    # packing_history: each seed's second cycle reads its first cycle's bed, so it may only start after it
    (tmp_path / "c.toml").write_text(CAMPAIGN)
    out = tmp_path / "reused.h5"
    proc = _dem(slurm_env, tmp_path / "c.toml", out, "--effect", "packing_history")
    assert proc.returncode == 0, proc.stderr
    jobs = out.with_name(out.name + ".jobs")
    tasks = {p.name.rsplit("-", 1)[1]: p.read_text().split() for p in (jobs / SLURM_DIR).glob("*.tasks")}
    assert tasks == {"settle.tasks": ["seed01", "seed02"], "cycle1.tasks": ["seed01/p0001", "seed02/p0003"],
                     "cycle2.tasks": ["seed01/p0002", "seed02/p0004"]}
    with h5py.File(out, "r") as f:
        assert len(str(f["dem"].attrs["slurm_jobs"]).split(",")) == 3
    assert sorted(_peaks(out)) == [(10.0, 1), (10.0, 2), (60.0, 1), (60.0, 2)]
    assert (jobs / "seed01" / "p0001" / "recycled.restart").exists()
