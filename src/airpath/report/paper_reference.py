"""The study's numbers that the findings compare against, in one table.

The study: ACC 2022, model predictive air-path control of a diesel engine (GT-Power plant with
transient wall temperatures). Each row names where the number stands in the paper. Changes are
of the mean absolute prediction / tracking error against the reference (Model A, MPC-A), in %
(negative = smaller error). Only numbers a finding reads are here (a test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperNumber:
    """One number of the study: ``value`` in ``unit``, found at ``where`` (Table / Sec. / Fig.)."""

    key: str
    quantity: str
    value: float
    unit: str
    where: str


def _change(artefact: str, cycle: str, name: str, output: str, value: float,
            where: str) -> PaperNumber:
    ref = "Model A" if artefact == "validation" else "MPC-A"
    return PaperNumber(change_key(artefact, cycle, name, output),
                       f"change of mean |e_{output}| of {name} against {ref} over the "
                       f"{cycle.upper()}", value, "%", where)


def change_key(artefact: str, cycle: str, name: str, output: str) -> str:
    """Key of an error change: artefact 'validation' | 'closed_loop', name 'B' | 'mpc_B' ...,
    output 'p_im' | 'x_egr'."""
    return f"{artefact}.{cycle}.{name}.{output}"


#: The rows (the paper's FTP / WHTC numbers as printed, rounded there).
PAPER_NUMBERS = (
    _change("validation", "ftp", "B", "p_im", -30.0, "Table I"),
    _change("validation", "ftp", "C", "p_im", -29.1, "Table I"),
    _change("validation", "ftp", "C", "x_egr", -5.8, "Table I"),
    _change("closed_loop", "ftp", "mpc_B", "p_im", -10.6, "Table II"),
    _change("closed_loop", "ftp", "mpc_C", "p_im", -15.3, "Table II"),
    _change("closed_loop", "ftp", "ff_only", "p_im", 77.31, "Table II"),
    _change("closed_loop", "ftp", "ff_only", "x_egr", 192.0, "Table II"),
    _change("closed_loop", "whtc", "mpc_B", "p_im", -2.4, "Table III"),
    _change("closed_loop", "whtc", "mpc_C", "p_im", -6.6, "Table III"),
    _change("closed_loop", "whtc", "mpc_B", "x_egr", 6.3, "Table III"),
    _change("closed_loop", "whtc", "mpc_C", "x_egr", -11.0, "Table III"),
    _change("closed_loop", "whtc", "ff_only", "p_im", 24.24, "Table III"),
    _change("closed_loop", "whtc", "ff_only", "x_egr", 339.4, "Table III"),
    PaperNumber("tip_in_out.response_time_max_s", "response time of every MPC at tip-in/out, "
                "below", 2.0, "s", "Sec. V.A, Fig. 10"),
    PaperNumber("tip_in_out.overshoot_max_pct", "overshoot of every MPC at tip-in/out, below",
                5.0, "%", "Sec. V.A, Fig. 10"),
    PaperNumber("control_period_ms", "sampling and control update period", 20.0, "ms",
                "Sec. V"),
)
PAPER = {row.key: row for row in PAPER_NUMBERS}


def paper_value(key: str) -> float:
    """The study's number under ``key`` (in its row's unit)."""
    return PAPER[key].value


def paper_cycles(artefact: str) -> tuple[str, ...]:
    """The cycles the study reports for ``artefact`` ('validation' | 'closed_loop'), sorted."""
    return tuple(sorted({k.split(".")[1] for k in PAPER if k.startswith(f"{artefact}.")}))
