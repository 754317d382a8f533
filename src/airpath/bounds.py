"""The loop's bounds: the hard input bounds every controller keeps and the soft state bounds the
MPC holds and the study measures violations against (config ``mpc``: u_min, u_max, x_min,
x_max).

Units: u = (EGR [% open], VGT [% closed]), x = (p_im [bar], x_egr [-]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from airpath.errors import InputError, section_spec

FIELDS = ("u_min", "u_max", "x_min", "x_max")
SOURCE = "config mpc"


def pair(value, name: str, source: str = SOURCE, allow_none: bool = False,
         sign: float = 0.0) -> tuple[float, float]:
    """A length-2 tuple of floats; None entries become sign * inf when allowed."""
    try:
        vals = list(value)
    except TypeError:
        raise InputError(source, name, "a list of 2 numbers", value) from None
    if len(vals) != 2:
        raise InputError(source, name, "a list of 2 numbers", value)
    out = []
    for v in vals:
        if v is None and allow_none:
            out.append(sign * math.inf)
            continue
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise InputError(source, name, "a list of 2 numbers", value) from None
        if math.isnan(f) or (math.isinf(f) and not allow_none):
            raise InputError(source, name, "finite numbers", value)
        out.append(f)
    return (out[0], out[1])


@dataclass(frozen=True)
class ControlBounds:
    """u_min, u_max (2,) [%]: hard input bounds (finite, u_max > u_min entrywise); x_min, x_max
    (2,) [bar, -]: soft state bounds (a None entry: unbounded, -inf or +inf; x_max > x_min
    entrywise), both None where not given (the input bounds alone)."""

    u_min: tuple[float, float]
    u_max: tuple[float, float]
    x_min: tuple[float, float] | None = None
    x_max: tuple[float, float] | None = None

    def __post_init__(self):
        u_min, u_max = pair(self.u_min, "u_min"), pair(self.u_max, "u_max")
        checks = [(u_min, u_max, "u_max")]
        x_given = (self.x_min is not None, self.x_max is not None)
        if any(x_given):
            if not all(x_given):
                missing = "x_max" if x_given[0] else "x_min"
                raise InputError(SOURCE, missing, "both state bounds or neither", None)
            x_min = pair(self.x_min, "x_min", allow_none=True, sign=-1.0)
            x_max = pair(self.x_max, "x_max", allow_none=True, sign=1.0)
            checks.insert(0, (x_min, x_max, "x_max"))
            object.__setattr__(self, "x_min", x_min)
            object.__setattr__(self, "x_max", x_max)
        for lo, hi, name in checks:
            for i in range(2):
                if not hi[i] > lo[i]:
                    raise InputError(SOURCE, name, f"{name[0]}_max > {name[0]}_min entrywise",
                                     {"min": lo, "max": hi})
        object.__setattr__(self, "u_min", u_min)
        object.__setattr__(self, "u_max", u_max)

    def state(self, where: str) -> tuple[tuple[float, float], tuple[float, float]]:
        """(x_min, x_max); InputError naming ``where`` when only the input bounds are given."""
        if self.x_min is None:
            raise InputError(where, "x_min/x_max", "the soft state bounds",
                             "the input bounds alone")
        return self.x_min, self.x_max

    @classmethod
    def from_config(cls, section: dict, source: str = "config: mpc") -> ControlBounds:
        """From the bounds of the mpc section (u_min and u_max, x_min and x_max where given;
        another key is an error); InputError naming the field."""
        return section_spec(cls, section, source)
