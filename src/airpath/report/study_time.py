"""How long the study took: CPU and wall per stage from the jobs' benchmark files, and the
critical path, the chain of dependent jobs with the largest summed wall time (what bounds the
study's wall time however many cores run it).

A job is its benchmark file ``benchmarks/<stage>/<job>.tsv`` (tab-separated, ``s`` wall and
``cpu_time`` [s]). Its CPU time is the job's own count, the last line its log
``logs/<stage>/<job>.log`` writes (airpath.logs.run_logged); only where the log has none, the
benchmark's ``cpu_time``, which is Snakemake's last sample of the job's processes (every 0.5 s
for the first 15 s, then every 30 s: up to 30 s short, docs/study-time-cpu.md). Its
dependencies and start and end come from the workflow's job records
(JSON files, one per output, with ``rule``, ``input``, ``log``, ``starttime`` and
``endtime`` [s since the epoch]: Snakemake writes them below ``.snakemake/metadata``), joined on
the job's log file ``logs/<stage>/<job>.log``, which every rule of the study writes beside its
benchmark.

    python -m airpath.report.study_time [results] [--metadata .snakemake/metadata]
"""

from __future__ import annotations

import argparse
import base64
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from airpath.logs import CPU_FIELD

_CPU_LINE = re.compile(re.escape(CPU_FIELD).replace(re.escape("{:.1f}"), r"([0-9.]+)"))


@dataclass
class Job:
    """One job: name ``<stage>/<job>``, wall and CPU time [s] (``cpu_sampled``: the CPU is
    Snakemake's sample, a lower bound, not the job's own count), rule, start and end [s since
    the epoch; NaN without a record], input and output files (normalised paths)."""

    name: str
    stage: str
    wall_s: float
    cpu_s: float
    cpu_sampled: bool = False
    rule: str = ""
    start_s: float = math.nan
    end_s: float = math.nan
    inputs: set[str] = field(default_factory=set)
    outputs: set[str] = field(default_factory=set)


def _norm(path: str | os.PathLike, base: str | os.PathLike = ".") -> str:
    """An absolute normalised path (a relative one taken from ``base``)."""
    return os.path.normpath(os.path.join(os.path.abspath(base), path))


def read_records(metadata_dir: str | os.PathLike) -> dict[str, dict]:
    """{log file: record} of the job records below ``metadata_dir`` (outputs merged per job;
    relative paths are the workflow's working folder's, the folder holding ``.snakemake``:
    every path is made absolute); {} when the folder does not exist. A record that is not JSON
    is skipped."""
    out: dict[str, dict] = {}
    d = Path(metadata_dir)
    if not d.is_dir():
        return out
    workdir = d.resolve().parent.parent
    for f in d.rglob("*"):
        if not f.is_file():
            continue
        # the output's path, URL-safe base64, split into folders "@<part>" when long
        b64 = "".join(part.lstrip("@") for part in f.relative_to(d).parts)
        try:
            output = base64.urlsafe_b64decode(b64).decode()
            rec = json.loads(f.read_text())
        except (ValueError, UnicodeDecodeError, OSError):
            continue
        for log in rec.get("log") or ():
            job = out.setdefault(_norm(log, workdir), {
                "rule": rec.get("rule", ""), "outputs": set(), "inputs": set(),
                "start": math.inf, "end": -math.inf})
            job["outputs"].add(_norm(output, workdir))
            job["inputs"].update(_norm(p, workdir) for p in rec.get("input") or ())
            if rec.get("starttime") is not None:
                job["start"] = min(job["start"], float(rec["starttime"]))
            if rec.get("endtime") is not None:
                job["end"] = max(job["end"], float(rec["endtime"]))
    return out


def logged_cpu_s(log: str | os.PathLike) -> float | None:
    """The CPU time [s] a job's log gives on its last line that has one (airpath.logs
    .run_logged); None without such a line or log."""
    try:
        found = _CPU_LINE.findall(Path(log).read_text(errors="replace"))
    except OSError:
        return None
    return float(found[-1]) if found else None


def read_jobs(benchmarks: list[str | os.PathLike], benchmarks_dir: str | os.PathLike,
              records: dict[str, dict] | None = None) -> list[Job]:
    """The jobs of the benchmark files below ``benchmarks_dir`` (its sibling ``logs`` holds the
    logs, and the CPU times ``logged_cpu_s`` reads), with their records (``read_records``)
    where there are any."""
    root = Path(benchmarks_dir)
    logs = root.parent / "logs"
    jobs = []
    for path in sorted(Path(p) for p in benchmarks):
        rel = path.relative_to(root)
        bench = pd.read_csv(path, sep="\t")
        log = logs / rel.with_suffix(".log")
        cpu_s = logged_cpu_s(log)
        job = Job(name=str(rel.with_suffix("")),
                  stage=rel.parts[0] if len(rel.parts) > 1 else rel.stem,
                  wall_s=float(bench["s"].sum()),
                  cpu_s=cpu_s if cpu_s is not None else float(
                      pd.to_numeric(bench["cpu_time"], errors="coerce").fillna(0).sum()),
                  cpu_sampled=cpu_s is None)
        rec = (records or {}).get(_norm(str(log)))
        if rec is not None:
            job.rule, job.inputs, job.outputs = rec["rule"], rec["inputs"], rec["outputs"]
            if math.isfinite(rec["start"]) and math.isfinite(rec["end"]):
                job.start_s, job.end_s = rec["start"], rec["end"]
        jobs.append(job)
    return jobs


def critical_path(jobs: list[Job]) -> list[Job]:
    """The chain of jobs, each an input's producer of the next, with the largest summed wall
    time (first job first); [] without dependency records."""
    producer = {o: j for j in jobs for o in j.outputs}
    best: dict[str, tuple[float, Job | None]] = {}

    def longest(job: Job, seen: frozenset) -> float:
        if job.name in best:
            return best[job.name][0]
        prev, t_prev = None, 0.0
        for f in job.inputs:
            dep = producer.get(f)
            if dep is None or dep is job or dep.name in seen:
                continue
            t = longest(dep, seen | {job.name})
            if t > t_prev:
                prev, t_prev = dep, t
        best[job.name] = (t_prev + job.wall_s, prev)
        return best[job.name][0]

    if not producer:
        return []
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(jobs) + 100))
    last = max(jobs, key=lambda j: longest(j, frozenset()))
    path = [last]
    while best[path[-1].name][1] is not None:
        path.append(best[path[-1].name][1])
    return path[::-1]


def stage_times(jobs: list[Job], path: list[Job] | None = None) -> pd.DataFrame:
    """Per stage: jobs, wall_s and cpu_s (sums over its jobs), critical_path_s (its jobs' wall
    on the critical path); a last row 'total'."""
    on_path = {j.name for j in (path or ())}
    rows: dict[str, dict] = {}
    for j in jobs:
        row = rows.setdefault(j.stage, {"stage": j.stage, "jobs": 0, "wall_s": 0.0,
                                        "cpu_s": 0.0, "critical_path_s": 0.0})
        row["jobs"] += 1
        row["wall_s"] += j.wall_s
        row["cpu_s"] += j.cpu_s
        row["critical_path_s"] += j.wall_s if j.name in on_path else 0.0
    cols = ["stage", "jobs", "wall_s", "cpu_s", "critical_path_s"]
    table = pd.DataFrame(list(rows.values()), columns=cols)
    total = {"stage": "total", "jobs": int(table.jobs.sum()), "wall_s": float(table.wall_s.sum()),
             "cpu_s": float(table.cpu_s.sum()),
             "critical_path_s": float(table.critical_path_s.sum())}
    return pd.concat([table, pd.DataFrame([total])], ignore_index=True)


def run_span_s(jobs: list[Job]) -> float:
    """First start to last end over the jobs with records [s]: the run's wall time when one
    run made them all (NaN without records)."""
    starts = [j.start_s for j in jobs if math.isfinite(j.start_s)]
    ends = [j.end_s for j in jobs if math.isfinite(j.end_s)]
    return max(ends) - min(starts) if starts and ends else math.nan


def summary_lines(jobs: list[Job], path: list[Job]) -> list[str]:
    """The run's span, CPU total and the critical path, as sentences."""
    cpu = sum(j.cpu_s for j in jobs)
    sampled = sum(j.cpu_sampled for j in jobs)
    span = run_span_s(jobs)
    lines = [f"{len(jobs)} jobs, {cpu:.0f} s of CPU; first start to last end "
             + (f"{span:.0f} s ({span / 60:.1f} min)" if math.isfinite(span) else "unknown")
             + " (the study's wall time when one run made every job; after partial reruns, "
             "the span of the runs)."]
    if sampled:
        lines.append(f"{sampled} of the jobs' logs give no CPU time: theirs is Snakemake's "
                     "last sample (a lower bound, up to 30 s short a job).")
    if path:
        t = sum(j.wall_s for j in path)
        lines.append(f"Critical path {t:.0f} s: " + " -> ".join(
            f"{j.name} ({j.wall_s:.0f} s)" for j in path) + ".")
    else:
        lines.append("Critical path: no job records (the workflow's .snakemake/metadata).")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m airpath.report.study_time",
                                 description="CPU and wall per stage and the critical path "
                                             "of a finished study")
    ap.add_argument("results", nargs="?", default="results")
    ap.add_argument("--metadata", default=".snakemake/metadata",
                    help="the workflow's job records (default: .snakemake/metadata)")
    args = ap.parse_args(argv)
    bench_dir = Path(args.results) / "benchmarks"
    files = sorted(bench_dir.rglob("*.tsv"))
    if not files:
        print(f"{bench_dir}: no benchmark files (expected benchmarks/<stage>/<job>.tsv)",
              file=sys.stderr)
        return 2
    jobs = read_jobs(files, bench_dir, read_records(args.metadata))
    path = critical_path(jobs)
    print(stage_times(jobs, path).round(1).to_string(index=False))
    print("\n".join(summary_lines(jobs, path)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
