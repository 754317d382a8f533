"""A killed run resumes (`snakemake --unlock`, then `snakemake --rerun-incomplete`) and gives the
same tables as the uninterrupted small study (run by .ci/run before the artefact checks)."""

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
# Wall-clock measurements differ between any two runs; everything else must be identical.
TIMING = ("solve_time", "run_time_")   # measured times differ between runs


def _snakemake(*args, **kw):
    return subprocess.Popen(["snakemake", "--cores", "2", "--quiet", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


@pytest.mark.artefacts
@pytest.mark.slow
def test_killed_run_resumes_with_the_same_tables(tmp_path):
    base = Path(os.environ.get("AIRPATH_RESULTS", "results-ci"))
    config = os.environ.get("AIRPATH_CONFIG", "config/ci.yaml")
    reference = ROOT / base / "tables"
    assert reference.is_dir(), f"run the small study first ({reference} missing)"
    out = "results-resume-test"
    shutil.rmtree(ROOT / out, ignore_errors=True)
    override = tmp_path / "resume.yaml"
    override.write_text(f"results_dir: {out}\n")
    args = ("--configfile", config, str(override))
    proc = _snakemake(*args, start_new_session=True)
    try:
        # Kill the whole process group (Snakemake and its running jobs) mid-way: once the
        # identification has started, while tuning jobs are still to come.
        deadline = time.time() + 600
        while not list((ROOT / out / "ident").glob("*.parquet")):
            assert proc.poll() is None, proc.stdout.read()
            assert time.time() < deadline, "the run did not reach the identification"
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        assert not (ROOT / out / "report.html").exists()
        # A killed Snakemake cannot remove its lock (a Ctrl-C'd one does): release it as
        # Snakemake's message says, then resume; the jobs that were running are incomplete.
        unlock = _snakemake(*args, "--unlock")
        assert unlock.wait(timeout=120) == 0, unlock.stdout.read()
        resumed = _snakemake(*args, "--rerun-incomplete")
        log, _ = resumed.communicate(timeout=1200)
        assert resumed.returncode == 0, log
        tables = sorted(p.name for p in reference.glob("*.csv"))
        assert tables and sorted(p.name for p in (ROOT / out / "tables").glob("*.csv")) == tables
        for name in tables:
            a = pd.read_csv(reference / name)
            b = pd.read_csv(ROOT / out / "tables" / name)
            keep = [c for c in a.columns if not any(t in c for t in TIMING)]
            pd.testing.assert_frame_equal(a[keep], b[keep], check_exact=False, rtol=1e-9,
                                          obj=name)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        shutil.rmtree(ROOT / out, ignore_errors=True)
