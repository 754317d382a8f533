"""Logging for long steps: one file per job (the path Snakemake's ``log:`` names) plus stderr,
and a progress reporter that writes percent-done lines."""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

#: The end-of-job line's CPU field, as airpath.report.study_time reads it back.
CPU_FIELD = "CPU {:.1f} s since the process started"


def get_logger(name: str, log_path: str | Path | None = None) -> logging.Logger:
    """A logger writing to ``log_path`` (created) and to stderr, with timestamps."""
    logger = logging.getLogger(f"airpath.{name}")
    logger.setLevel(logging.INFO)
    logger.propagate = False
    for h in list(logger.handlers):
        logger.removeHandler(h)
    fmt = logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s", "%H:%M:%S")
    stream = logging.StreamHandler(sys.stderr)
    stream.setFormatter(fmt)
    logger.addHandler(stream)
    if log_path is not None:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
        fh = logging.FileHandler(log_path, mode="w")
        fh.setFormatter(fmt)
        logger.addHandler(fh)
    return logger


class Progress:
    """Callable ``progress(done, total)`` that logs '<what>: 40% (40/99), 3.2 s' lines, at most
    one per ``every_pct`` percent and always the last one."""

    def __init__(self, logger: logging.Logger, what: str, every_pct: float = 10.0):
        self.logger, self.what, self.every = logger, what, every_pct
        self.t0 = time.perf_counter()
        self.last = -1e9

    def __call__(self, done: int, total: int) -> None:
        pct = 100.0 * done / max(total, 1)
        if pct - self.last >= self.every or done >= total:
            self.last = pct
            self.logger.info("%s: %3.0f%% (%d/%d), %.1f s", self.what, pct, done, total,
                             time.perf_counter() - self.t0)


def process_cpu_s() -> float:
    """CPU time [s] (user + system) of this process, all its threads, since it started,
    plus that of the child processes it has waited for."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run_logged(name: str, log_path: str | Path | None, fn, *args, **kwargs):
    """Run ``fn(logger, *args, **kwargs)``; an exception is written to the log before it
    propagates (so the job fails with a non-zero exit and the log says why). The last line
    gives the work's wall time and the process's CPU time (``process_cpu_s``, imports
    included)."""
    logger = get_logger(name, log_path)
    t0 = time.perf_counter()
    try:
        result = fn(logger, *args, **kwargs)
    except Exception:
        logger.exception("%s failed", name)
        raise
    logger.info("%s done in %.1f s (%s)", name, time.perf_counter() - t0,
                CPU_FIELD.format(process_cpu_s()))
    return result
