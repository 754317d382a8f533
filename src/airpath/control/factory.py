"""Build the named controllers of the study from their artefacts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import pandas as pd

from airpath.bounds import FIELDS as BOUND_FIELDS
from airpath.bounds import ControlBounds
from airpath.control.base import Controller, FeedForwardOnly
from airpath.control.mpc_controller import RegionScheduledMPC, weights_by_region
from airpath.errors import InputError
from airpath.lpv import LPVModel
from airpath.mpc import MPCConfig
from airpath.regions import RegionTable
from airpath.study import ControllerSpec, controller_spec


@dataclass(frozen=True)
class ControllerConfig:
    """What a controller is built with besides its tables: the MPC's config (the MPCs) and
    the loop's bounds (the PI's input bounds; an MPC's are its config's). None where the
    family reads none (feed-forward only)."""

    mpc: MPCConfig | None = None
    bounds: ControlBounds | None = None

    def __post_init__(self):
        if self.mpc is not None:
            if self.bounds is None:
                object.__setattr__(self, "bounds", self.mpc.bounds)
            elif self.bounds != self.mpc.bounds:
                raise InputError("controller config", "bounds", "the MPC config's own bounds",
                                 self.bounds)

    @classmethod
    def from_config(cls, section: dict | None, source: str = "config: mpc") -> ControllerConfig:
        """From the config a rule gives its controllers (common.smk: the MPC's section, the
        input bounds alone, or nothing for feed-forward only): an MPCConfig and its bounds,
        the bounds alone (airpath.bounds.FIELDS keys only), or neither."""
        if section is not None and not isinstance(section, Mapping):
            raise InputError(source, "mpc", "a mapping (a config section)", type(section).__name__)
        section = dict(section or {})
        if not section:
            return cls()
        if set(section) <= set(BOUND_FIELDS):
            return cls(bounds=ControlBounds.from_config(section, source))
        return cls(mpc=MPCConfig.from_config(section, source))   # its bounds: __post_init__


def _feed_forward(spec: ControllerSpec, **inputs) -> Controller:
    """Feed-forward only: needs no input."""
    return FeedForwardOnly()


def _mpc(spec: ControllerSpec, *, lpv: LPVModel | None, weights: pd.DataFrame | None,
         regions: RegionTable | None, mpc_cfg: MPCConfig | None, **inputs) -> Controller:
    """A region-scheduled MPC of ``spec``'s model (its fuel term and preview as ``spec`` says)."""
    name = spec.name
    if lpv is None or weights is None or regions is None or mpc_cfg is None:
        raise InputError(name, "inputs", "an LPV model, tuned weights, regions, MPC config")
    if not spec.fuel_disturbance:   # Model C without its measured fuel term
        mpc_cfg = replace(mpc_cfg, fuel_disturbance=False)
    if spec.preview and mpc_cfg.preview_steps == 0:
        raise InputError(name, "mpc.preview_s", "a preview > 0 (closed_loop.preview_s)",
                         mpc_cfg.preview_s)
    return RegionScheduledMPC(name, lpv, mpc_cfg, weights_by_region(weights, spec.model),
                              regions)


def _pi(spec: ControllerSpec, *, pi_gains: pd.DataFrame | None, regions: RegionTable | None,
        dt_s: float, bounds: ControlBounds | None, **inputs) -> Controller:
    """The gain-scheduled PI at period dt_s [s] within the input bounds u_min, u_max [%]."""
    from airpath.control.pi import GainScheduledPI

    if pi_gains is None or regions is None or bounds is None:
        raise InputError(spec.name, "inputs", "tuned PI gains, regions and input bounds")
    return GainScheduledPI.from_table(pi_gains, regions, dt_s=dt_s, u_min=bounds.u_min,
                                      u_max=bounds.u_max)


# family (airpath.study.ControllerSpec.family) -> builder(spec, **build_controller's inputs)
BUILDERS = {"ff": _feed_forward, "mpc": _mpc, "pi": _pi}


def build_controller(name: str, *, lpv: LPVModel | None = None, weights: pd.DataFrame | None = None,
                     regions: RegionTable | None = None, mpc_cfg: MPCConfig | None = None,
                     pi_gains: pd.DataFrame | None = None, dt_s: float = 0.02,
                     bounds: ControlBounds | None = None) -> Controller:
    """A controller of ``airpath.study.CONTROLLERS``: feed-forward only; an MPC (needs lpv,
    weights, regions, mpc_cfg; a preview MPC an mpc_cfg with preview_s > 0); or the PI (needs
    pi_gains, regions, the input bounds; dt_s)."""
    spec = controller_spec(name)
    return BUILDERS[spec.family](spec, lpv=lpv, weights=weights, regions=regions,
                                 mpc_cfg=mpc_cfg, pi_gains=pi_gains, dt_s=dt_s, bounds=bounds)


def _feed_forward_tables(name: str, **tables) -> dict:
    """Feed-forward only reads no table."""
    return {}


def _mpc_tables(name: str, *, config: ControllerConfig, lpv: pd.DataFrame | None,
                weights: pd.DataFrame | None, source: str, **tables) -> dict:
    """The LPV model (on the config's structure), the tuned weights and the MPC config."""
    if lpv is None or weights is None or config.mpc is None:
        raise InputError(name, "inputs", "the LPV table, the tuned weights and the MPC config")
    cfg = config.mpc
    return {"lpv": LPVModel.from_table(lpv, source=source, structure=cfg.structure),
            "weights": weights, "mpc_cfg": cfg}


def _pi_tables(name: str, *, config: ControllerConfig, dt_s: float,
               pi_gains: pd.DataFrame | None, **tables) -> dict:
    """The tuned gains, the input bounds and the period dt_s [s]."""
    if pi_gains is None or config.bounds is None:
        raise InputError(name, "inputs", "the tuned PI gains and the input bounds")
    return {"pi_gains": pi_gains, "bounds": config.bounds, "dt_s": dt_s}


# family -> build_controller's inputs (but regions) from the tables and the controller config
TABLE_INPUTS = {"ff": _feed_forward_tables, "mpc": _mpc_tables, "pi": _pi_tables}


def controller_from_tables(name: str, *, config: ControllerConfig, dt_s: float,
                           regions: pd.DataFrame | None = None, lpv: pd.DataFrame | None = None,
                           weights: pd.DataFrame | None = None,
                           pi_gains: pd.DataFrame | None = None, source: str = "lpv") -> Controller:
    """``build_controller`` from the artefacts' tables as read (None where the controller needs
    none) and its ControllerConfig (the MPC's config, the PI's input bounds); source names the
    LPV table in error messages."""
    family = controller_spec(name).family
    kw = {}
    if regions is not None:
        kw["regions"] = RegionTable.from_regions(regions)
    kw.update(TABLE_INPUTS[family](name, config=config, dt_s=dt_s, lpv=lpv, weights=weights,
                                   pi_gains=pi_gains, source=source))
    return build_controller(name, **kw)
