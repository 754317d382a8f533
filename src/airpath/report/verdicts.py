"""The machinery of the report's findings: a finding as data (:class:`FindingSpec`), the cases
it is evaluated over (:class:`Case`), what its measure derives (:class:`Outcome`), the row it
gives (:class:`Finding`), and :func:`evaluate`, the one loop over the specs. The study's
findings themselves are in :mod:`airpath.report.findings`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import pandas as pd

from airpath.errors import InputError
from airpath.report.paper_reference import PAPER, PaperNumber
from airpath.study import CONTROLLERS, STUDY_MPCS

#: Why a cycle of the study may be missing from this project.
MISSING_CYCLE_REASON = {
    "ftp": "the US heavy-duty FTP table is not shipped with this project (no faithful copy), "
           "so no FTP results exist",
}


@dataclass(frozen=True)
class Finding:
    """One claim of the study next to this run's number; ``holds`` None means not tested."""

    id: str
    claim: str
    study: str
    this_run: str
    holds: bool | None
    criterion: str = ""
    note: str = ""

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "not tested"}[self.holds]


@dataclass(frozen=True)
class Case:
    """One evaluation of a spec: its artefact (None = missing) and where it is from."""

    table: pd.DataFrame | None
    cycle: str = ""
    structure: str = ""
    controller: str = ""
    run_cycles: tuple[str, ...] = ()   # this run's cycles (for the reason a cycle is absent)

    @property
    def in_run(self) -> bool:
        return not self.cycle or self.cycle in self.run_cycles

    @property
    def where(self) -> str:
        """The claim's bracket: 'WHTC' or 'WHTC, delayed structure'."""
        return self.cycle.upper() + (f", {self.structure} structure" if self.structure else "")


@dataclass(frozen=True)
class Outcome:
    """What a spec's measure derives: this run's number, the verdict and a note; ``detail``
    is appended to the claim in brackets, ``id`` / ``study`` replace the spec's."""

    this_run: str
    holds: bool | None
    note: str = ""
    detail: str = ""
    id: str | None = None
    study: str | None = None


#: study text from (case, the spec's paper rows by key)
StudyText = Callable[[Case, Mapping[str, PaperNumber]], str]


@dataclass(frozen=True)
class FindingSpec:
    """One finding as data; :func:`evaluate` runs it over ``over``'s cases.

    ``over``: 'once', 'mpcs' (per MPC), 'run cycles', 'study and run cycles' (the study's
    ``study_cycles`` too, "not tested" when absent here) or 'study cycles'; ``by_structure``
    splits a cycle's table into its structures' blocks. ``claim`` is formatted with ``where``
    and ``controller``; ``missing`` (with ``cycle``) is the reason when the artefact is None;
    ``columns`` are read from it (missing: InputError from ``source``, or not tested with
    ``columns_missing`` when set); ``optional`` columns are read when present. ``paper``: the
    reference rows ``study`` reads. ``measure(table, case)`` gives the Outcome(s).
    """

    id: str
    artefact: str
    over: str
    claim: str
    study: str | StudyText
    criterion: str
    measure: Callable[[pd.DataFrame, Case], Outcome | list[Outcome]]
    missing: str
    columns: tuple[str, ...]
    source: str = ""
    columns_missing: str | None = None
    optional: tuple[str, ...] = ()
    paper: tuple[str, ...] = ()
    study_cycles: tuple[str, ...] = ()
    by_structure: bool = False
    criterion_if_absent: bool = True    # the criterion beside "not tested: no such cycle"


def controller_label(name: str) -> str:
    """'mpc_A' -> 'MPC-A', 'ff_only' -> 'FF only', 'pi' -> 'PI' (the study's short names)."""
    return CONTROLLERS[name].short if name in CONTROLLERS else name


def require_columns(df: pd.DataFrame, columns, source: str) -> None:
    for c in columns:
        if c not in df.columns:
            raise InputError(source, c, f"column present (have {list(df.columns)})", "missing")


def untested(why: str, **kw) -> Outcome:
    return Outcome("—", None, f"not tested: {why}", **kw)


def missing_cycle_reason(cycle: str, have) -> str:
    if cycle in MISSING_CYCLE_REASON:
        return MISSING_CYCLE_REASON[cycle]
    return f"no {cycle.upper()} cycle in this run (cycles: {', '.join(sorted(have)) or 'none'})"


def _by_structure(case: Case) -> list[Case]:
    """A validation table's blocks per model structure, in table order (the case itself if it
    has no structure column)."""
    t = case.table
    if t is None or "structure" not in t.columns:
        return [case]
    return [replace(case, table=t[t.structure == st], structure=st) for st in t.structure.unique()]


def cases(spec: FindingSpec, artefact) -> list[Case]:
    """The cases ``spec`` is evaluated over; ``artefact`` is a table or {cycle: table}."""
    if spec.over == "once":
        return [Case(artefact)]
    if spec.over == "mpcs":
        return [Case(artefact, controller=m) for m in STUDY_MPCS]
    tables: Mapping[str, pd.DataFrame | None] = artefact
    cycles = {"run cycles": sorted(tables), "study cycles": list(spec.study_cycles),
              "study and run cycles": sorted(set(spec.study_cycles) | set(tables))}[spec.over]
    out = [Case(tables.get(cy), cycle=cy, run_cycles=tuple(tables)) for cy in cycles]
    return [s for cs in out for s in _by_structure(cs)] if spec.by_structure else out


def _evaluate_one(spec: FindingSpec, case: Case) -> list[Finding]:
    """The spec's Finding row(s) for one case."""
    claim = spec.claim.format(where=case.where, controller=controller_label(case.controller))
    study = spec.study if isinstance(spec.study, str) else \
        spec.study(case, {k: PAPER[k] for k in spec.paper})
    if not case.in_run:
        reason = missing_cycle_reason(case.cycle, case.run_cycles)
        outcomes = [untested(reason)]
        criterion = spec.criterion if spec.criterion_if_absent else ""
    elif case.table is None:
        outcomes, criterion = [untested(spec.missing.format(cycle=case.cycle))], spec.criterion
    elif spec.columns_missing and not set(spec.columns) <= set(case.table.columns):
        outcomes, criterion = [untested(spec.columns_missing)], spec.criterion
    else:
        require_columns(case.table, spec.columns, spec.source.format(cycle=case.cycle))
        outcomes, criterion = spec.measure(case.table, case), spec.criterion
    if isinstance(outcomes, Outcome):
        outcomes = [outcomes]
    return [Finding(o.id or spec.id, f"{claim} [{o.detail}]" if o.detail else claim,
                    o.study or study, o.this_run, o.holds, criterion, o.note) for o in outcomes]


def evaluate(specs: Sequence[Sequence[FindingSpec]], artefacts: Mapping) -> list[Finding]:
    """The one loop: every spec over its cases, in order. ``artefacts``: 'step', 'tip_in_out'
    (tables or None) and 'validation', 'closed_loop' ({cycle: table or None})."""
    out: list[Finding] = []
    for group in specs:
        for case in cases(group[0], artefacts[group[0].artefact]):
            for spec in group:
                out += _evaluate_one(spec, case)
    return out
