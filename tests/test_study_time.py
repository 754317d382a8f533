"""Study time: stage sums from benchmark files, the critical path from the job records."""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys

import pytest

from airpath.logs import CPU_FIELD
from airpath.report.study_time import (
    critical_path,
    logged_cpu_s,
    main,
    read_jobs,
    read_records,
    run_span_s,
    stage_times,
    summary_lines,
)

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def bench(root, rel, wall_s, cpu_s):
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(HEADER + f"{wall_s}\t0:00:01\t1\t1\t1\t1\t0\t0\t99\t{cpu_s}\n")
    return p


def record(meta, output, rule, inputs, log, start, end, split=False):
    """A job record as the workflow writes it: the output's path in URL-safe base64 as the
    file name, split into "@" folders when long."""
    b64 = base64.urlsafe_b64encode(output.encode()).decode()
    path = meta / ("@" + b64[:10]) / b64[10:] if split else meta / b64
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"rule": rule, "input": inputs, "log": [log],
                                "starttime": start, "endtime": end}))


def test_stage_sums(tmp_path):
    root = tmp_path / "benchmarks"
    files = [bench(root, "tuning/A_1.tsv", 12.5, 12.0), bench(root, "tuning/A_2.tsv", 7.5, 7.0),
             bench(root, "closed_loop/whtc/mpc_A.tsv", 8.9, 8.8),
             bench(root, "closed_loop/tip_in_out.tsv", 1.1, 1.0),
             bench(root, "solo.tsv", 2.0, 1.5)]
    bench(root, "tuning/left_from_an_earlier_config.tsv", 100.0, 100.0)   # not declared
    t = stage_times(read_jobs(files, root)).set_index("stage")
    assert list(t.index) == ["closed_loop", "solo", "tuning", "total"]
    assert t.loc["tuning", "wall_s"] == pytest.approx(20.0)
    assert t.loc["tuning", "cpu_s"] == pytest.approx(19.0)
    assert t.loc["tuning", "jobs"] == 2
    assert t.loc["closed_loop", "wall_s"] == pytest.approx(10.0)
    assert t.loc["total", "wall_s"] == pytest.approx(32.0)
    assert t.loc["total", "jobs"] == 5
    assert t.loc["total", "critical_path_s"] == 0.0   # no records, no path


def test_no_benchmarks():
    t = stage_times([])
    assert list(t.stage) == ["total"] and t.wall_s.iloc[0] == 0.0


def test_critical_path_is_the_longest_chain_of_dependencies(tmp_path):
    """a -> b -> d and a -> c -> d: the path takes the slower branch c, though b ran last."""
    res = tmp_path / "results"
    root, meta = res / "benchmarks", tmp_path / "metadata"
    walls = {"plant/a": 10.0, "ident/b": 5.0, "tuning/c": 20.0, "report/d": 1.0}
    files = [bench(root, f"{name}.tsv", w, w) for name, w in walls.items()]
    deps = {"plant/a": [], "ident/b": ["plant/a"], "tuning/c": ["plant/a"],
            "report/d": ["ident/b", "tuning/c"]}
    start = {"plant/a": 0.0, "tuning/c": 10.0, "ident/b": 30.0, "report/d": 35.0}
    for name, ins in deps.items():
        for k in (1, 2):   # two outputs per job: one record each
            record(meta, f"{res}/{name}.{k}", name.split("/")[1], [f"{res}/{i}.1" for i in ins],
                   f"{res}/logs/{name}.log", start[name], start[name] + walls[name],
                   split=(k == 2))
    recs = read_records(meta)
    assert len(recs) == 4 and all(len(r["outputs"]) == 2 for r in recs.values())
    jobs = read_jobs(files, root, recs)
    path = critical_path(jobs)
    assert [j.name for j in path] == ["plant/a", "tuning/c", "report/d"]
    t = stage_times(jobs, path).set_index("stage")
    assert t.loc["total", "critical_path_s"] == pytest.approx(31.0)
    assert t.loc["ident", "critical_path_s"] == 0.0
    assert run_span_s(jobs) == pytest.approx(36.0)


def test_command_prints_the_stages_and_fails_without_benchmarks(tmp_path, capsys):
    assert main([str(tmp_path / "none")]) == 2
    assert "no benchmark files" in capsys.readouterr().err
    bench(tmp_path / "results" / "benchmarks", "plant/a.tsv", 3.0, 2.0)
    assert main([str(tmp_path / "results"), "--metadata", str(tmp_path / "missing")]) == 0
    out = capsys.readouterr().out
    assert "plant" in out and "no job records" in out


def test_relative_record_paths_are_the_working_folders(tmp_path, monkeypatch):
    """Records name paths relative to the folder holding .snakemake; the benchmarks may be
    given by absolute path, and from another current folder."""
    root = tmp_path / "results" / "benchmarks"
    files = [bench(root, "plant/a.tsv", 4.0, 4.0), bench(root, "ident/b.tsv", 2.0, 2.0)]
    meta = tmp_path / ".snakemake" / "metadata"
    record(meta, "results/plant/a.parquet", "a", [], "results/logs/plant/a.log", 0.0, 4.0)
    record(meta, "results/ident/b.parquet", "b", ["results/plant/a.parquet"],
           "results/logs/ident/b.log", 4.0, 6.0)
    monkeypatch.chdir(tmp_path.parent)
    jobs = read_jobs(files, root, read_records(meta))
    assert [j.rule for j in jobs] == ["b", "a"]   # sorted by benchmark path
    assert [j.name for j in critical_path(jobs)] == ["plant/a", "ident/b"]


BURN = "import time\nt = time.process_time()\nwhile time.process_time() - t < {s}: pass\n"


def test_a_jobs_log_counts_its_own_and_its_childrens_cpu(tmp_path):
    """run_logged's last line: the CPU of the process and of the children it waited for. A
    process burns 0.3 s itself and 0.4 s in a child; Snakemake's sampling would see neither
    (the job ends before its first 0.5 s sample)."""
    log = tmp_path / "logs" / "plant" / "a.log"
    job = ("import subprocess, sys, time\n"
           "from airpath.logs import run_logged\n"
           "def work(logger):\n"
           f"    exec({BURN.format(s=0.3)!r})\n"
           f"    subprocess.run([sys.executable, '-c', {BURN.format(s=0.4)!r}], check=True)\n"
           f"run_logged('a', {str(log)!r}, work)\n")
    t0 = os.times()
    subprocess.run([sys.executable, "-c", job], check=True, capture_output=True)
    t1 = os.times()
    cpu_s = logged_cpu_s(log)
    assert cpu_s is not None and cpu_s >= 0.7 - 0.02
    # no more than the test's own count of that process tree (rounded to 0.1 s in the log)
    assert cpu_s <= (t1.children_user + t1.children_system
                     - t0.children_user - t0.children_system) + 0.05
    assert logged_cpu_s(tmp_path / "missing.log") is None


def test_the_cpu_is_the_logs_where_it_gives_one(tmp_path):
    res = tmp_path / "results"
    root = res / "benchmarks"
    files = [bench(root, "ident/model_A.tsv", 28.8, 14.4),   # sampled at 15 s
             bench(root, "plant/b.tsv", 3.0, 2.0)]            # its log says nothing
    log = res / "logs" / "ident" / "model_A.log"
    log.parent.mkdir(parents=True)
    log.write_text("12:00:00 airpath.identify INFO identify done in 26.0 s "
                   f"({CPU_FIELD.format(27.96)})\n")
    jobs = {j.name: j for j in read_jobs(files, root)}
    assert jobs["ident/model_A"].cpu_s == pytest.approx(28.0)   # the log's 28.0 s, not 14.4
    assert not jobs["ident/model_A"].cpu_sampled
    assert jobs["plant/b"].cpu_s == pytest.approx(2.0) and jobs["plant/b"].cpu_sampled
    lines = summary_lines(list(jobs.values()), [])
    assert "30 s of CPU" in lines[0] and lines[1].startswith("1 of the jobs' logs give no CPU")
