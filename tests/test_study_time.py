"""Study time: stage sums from benchmark files, the critical path from the job records."""

from __future__ import annotations

import base64
import json

import pytest

from airpath.report.study_time import (
    critical_path,
    main,
    read_jobs,
    read_records,
    run_span_s,
    stage_times,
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
