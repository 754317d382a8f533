"""Config section ``tuning`` as the spec the calibration takes, built once per job from the
section the job gets (common.smk tuning_params gives each controller family the keys it reads,
so a field a family does not read is None in its job).

The library's calibration functions (airpath.tuning.pair, .experiment, .families, .example) take
a TuningConfig and never index the section themselves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from airpath.errors import InputError, section_spec
from airpath.tuning.cycle_score import CycleObjectiveConfig

SOURCE = "config: tuning"


@dataclass(frozen=True)
class StepExperiment:
    """Fuel steps of ``fuel_step_mm3`` up ('rise') and down ('fall') from the nominal fuel,
    clamped to the grid; ``t_before_s`` of steady operation, ``t_after_s`` of response."""

    fuel_step_mm3: float = 10.0
    t_before_s: float = 0.5
    t_after_s: float = 3.0

    def __post_init__(self):
        if not self.fuel_step_mm3 > 0:
            raise InputError("config: tuning", "fuel_step_mm3", "a positive step",
                             self.fuel_step_mm3)
        if not (self.t_before_s > 0 and self.t_after_s > 0):
            raise InputError("config: tuning", "t_before_s/t_after_s", "positive durations")


@dataclass(frozen=True)
class TipInOut:
    """The tip-in and tip-out (config closed_loop.tip_in_out): fuel fuel_low_mm3 -> fuel_high_mm3
    and back [mm^3/cycle] at speed_rpm [rpm], t_before_s of steady operation, t_after_s of
    response [s]."""

    speed_rpm: float
    fuel_low_mm3: float
    fuel_high_mm3: float
    t_before_s: float
    t_after_s: float

    @classmethod
    def from_config(cls, section: Mapping) -> TipInOut:
        return cls(**section)


@dataclass(frozen=True)
class SearchSpace:
    """A search's start and bounds in log10 of each parameter {name: value} and {name: (lo, hi)};
    the parameters are searched in start_log10's order."""

    start_log10: dict[str, float]
    bounds_log10: dict[str, tuple[float, float]]

    @classmethod
    def from_config(cls, section: Mapping, source: str) -> SearchSpace:
        for key in ("start_log10", "bounds_log10"):
            if key not in section:
                raise InputError(source, key, "present", "missing")
        return cls(dict(section["start_log10"]),
                   {k: tuple(v) for k, v in section["bounds_log10"].items()})


@dataclass(frozen=True)
class SearchSettings:
    """The search method, its budget of evaluations and its seed (tuning.search)."""

    method: str
    max_evaluations: int
    seed: int


@dataclass(frozen=True)
class ExamplePoint:
    """The study's Fig. 8 point: speed [rpm], fuel [mm^3/cycle] and the model whose MPC runs."""

    speed_rpm: float
    fuel_mm3: float
    model: str


@dataclass(frozen=True)
class LimitSettings:
    """Block layout, move penalty and solver settings of the plant's response limit
    (airpath.tuning.limits.response_limit; config ``tuning.limits``)."""

    block_s: float = 0.1
    fine_s: float = 2.0
    growth: float = 1.5
    max_block_s: float = 2.0
    move_weight_s: float = 0.01
    fd_step_pct: float = 0.1
    max_iterations: int = 20
    solver: str = "least_squares"

    def __post_init__(self):
        for name in ("block_s", "max_block_s", "fd_step_pct"):
            if not getattr(self, name) > 0:
                raise InputError("config: tuning.limits", name, "a positive number",
                                 getattr(self, name))
        if not self.fine_s >= 0:
            raise InputError("config: tuning.limits", "fine_s", ">= 0", self.fine_s)
        if not self.growth >= 1:
            raise InputError("config: tuning.limits", "growth", ">= 1", self.growth)
        if not self.move_weight_s >= 0:
            raise InputError("config: tuning.limits", "move_weight_s", ">= 0",
                             self.move_weight_s)
        if self.solver not in ("least_squares", "l-bfgs-b"):
            raise InputError("config: tuning.limits", "solver", "least_squares or l-bfgs-b",
                             self.solver)
        if not self.max_iterations >= 1:
            raise InputError("config: tuning.limits", "max_iterations", ">= 1",
                             self.max_iterations)

    @classmethod
    def from_config(cls, cfg: dict | None, source: str = "config: tuning.limits"
                    ) -> LimitSettings:
        return section_spec(cls, cfg, source)


@dataclass(frozen=True)
class TuningConfig:
    """The calibration's settings (config section ``tuning``); None where the job's section
    lacks the key.

    desired: {output: {tau_s, overshoot_pct}} (G(z) needs the period: desired_responses);
    t90_max_s, overshoot_max_pct: {output: target} of the spec; step: the fuel steps; min_step:
    {output: smallest scored target change}; x_egr_scale [1/(-)], p_im_scale_bar [bar]: the
    MPC weights' normalisation; cycle: the cycle windows' objective; search: method, budget,
    seed; mpc_space / pi_space: the MPC's (tuning.search) and the PI's (tuning.pi) start and
    bounds; slowest_mode_s: the certificate's margin [s]; example_point: Fig. 8's; limits:
    the response limits' settings (tuning.limits).
    """

    desired: dict | None = None
    t90_max_s: dict[str, float] | None = None
    overshoot_max_pct: dict[str, float] | None = None
    points_per_region: int | None = None
    step: StepExperiment | None = None
    min_step: dict[str, float] | None = None
    x_egr_scale: float | None = None
    p_im_scale_bar: float | None = None
    cycle: CycleObjectiveConfig | None = None
    step_violation_weight: float | None = None
    search: SearchSettings | None = None
    mpc_space: SearchSpace | None = None
    pi_space: SearchSpace | None = None
    slowest_mode_s: float | None = None
    example_point: ExamplePoint | None = None
    limits: LimitSettings | None = None

    @classmethod
    def from_config(cls, section: Mapping, source: str = SOURCE) -> TuningConfig:
        """From the (whole or a family's part of the) ``tuning`` section, schema-checked."""
        if not isinstance(section, Mapping):
            raise InputError(source, "tuning", "a mapping", type(section).__name__)
        s = section
        spec = s.get("spec") or {}
        step = None
        if all(k in s for k in ("fuel_step_mm3", "t_before_s", "t_after_s")):
            step = StepExperiment(s["fuel_step_mm3"], s["t_before_s"], s["t_after_s"])
        cycle = s.get("cycle")
        search = s.get("search")
        ex = s.get("example_point")
        return cls(
            desired=dict(s["desired"]) if "desired" in s else None,
            t90_max_s=dict(spec["t90_max_s"]) if "t90_max_s" in spec else None,
            overshoot_max_pct=(dict(spec["overshoot_max_pct"]) if "overshoot_max_pct" in spec
                               else None),
            points_per_region=s.get("points_per_region"),
            step=step,
            min_step=s.get("min_step"),
            x_egr_scale=s.get("x_egr_scale"),
            p_im_scale_bar=s.get("p_im_scale_bar"),
            cycle=CycleObjectiveConfig.from_config(cycle) if cycle else None,
            step_violation_weight=(cycle or {}).get("step_violation_weight"),
            search=(SearchSettings(search["method"], search["max_evaluations"], search["seed"])
                    if search and "method" in search else None),
            mpc_space=(SearchSpace.from_config(search, f"{source}.search")
                       if search and "start_log10" in search else None),
            pi_space=SearchSpace.from_config(s["pi"], f"{source}.pi") if "pi" in s else None,
            slowest_mode_s=(s["certificate"]["slowest_mode_s"] if "certificate" in s
                            else None),
            example_point=(ExamplePoint(float(ex["speed_rpm"]), float(ex["fuel_mm3"]),
                                        str(ex["model"])) if ex else None),
            limits=LimitSettings.from_config(s["limits"]) if "limits" in s else None,
        )

    def need(self, name: str):
        """The field ``name``, or InputError naming it where the job's section lacked it."""
        value = getattr(self, name)
        if value is None:
            raise InputError(SOURCE, name, "set (the job's tuning section lacks it)", "none")
        return value
