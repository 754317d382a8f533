"""Engine parameters: the published Wahlstrom-Eriksson set, rescaled to the study's engine.

The published set (13 L, 6 cylinders; Wahlstrom & Eriksson, Proc. IMechE D 225(7), 2011) is read
from its CSV, rescaled to a smaller engine by a volume scale k_v and a flow scale k_f (see
``build_params``), and extended with the wall-temperature model of Case I / Case II. Every value is
SI (Pa, K, kg/s, m^3, m^2, rad/s, J). ``EngineParams.to_vector`` gives the flat float array the
compiled right-hand side reads, in field order.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from airpath.errors import InputError

PUBLISHED_DISPLACEMENT_L = 12.74
PUBLISHED_REFERENCE_SPEED_RPM = 2000.0
# Turbine efficiency: "published" keeps the fit's near-step of c_m at c_m2 (0 -> 1.4 over
# w_tlin - c_m2, about 39 rad/s after rescaling); "smooth" spreads it over a band of half-width
# C_M_BAND_FRACTION * c_m2 on either side (docs/turbine-efficiency-smoothing.md).
TURBINE_EFFICIENCY_MODES = ("smooth", "published")
C_M_BAND_FRACTION = 0.2


@dataclass(frozen=True)
class EngineParams:
    """All constants of the mean-value model (SI units)."""

    # gas properties
    c_pa: float  # J/(kg K), air
    c_pe: float  # J/(kg K), exhaust
    R_a: float  # J/(kg K)
    R_e: float  # J/(kg K)
    c_va: float  # J/(kg K)
    gamma_a: float
    gamma_e: float
    gamma_c: float  # in-cylinder, for the ideal Otto-Seiliger efficiency
    # ambient and intercooler
    T_amb: float  # K
    p_amb: float  # Pa
    T_im: float  # K, intake manifold (intercooled, constant)
    # manifolds
    V_im: float  # m^3
    V_em: float  # m^3
    # engine
    r_c: float  # compression ratio
    V_d: float  # m^3, total displacement
    q_HV: float  # J/kg
    AFs: float  # stoichiometric air/fuel ratio
    n_cyl: float
    X_Oc: float  # oxygen mass fraction of air
    # cylinder flow, exhaust temperature, torque
    c_vol1: float  # 1/sqrt(Pa)
    c_vol2: float  # 1/sqrt(rpm)
    c_vol3: float
    eta_sc: float
    x_cv: float
    eta_igch: float
    c_fr1: float
    c_fr2: float
    c_fr3: float
    # EGR valve
    A_egrmax: float  # m^2
    c_egr1: float
    c_egr2: float
    c_egr3: float
    Pi_egropt: float
    K_egr: float
    tau_egr1: float  # s
    tau_egr2: float  # s
    tau_degr: float  # s, transport delay
    # turbine and VGT
    A_vgtmax: float  # m^2
    R_t: float  # m
    BSR_opt: float
    c_m1: float
    c_m2: float  # rad/s
    c_m3: float
    w_tlin: float  # rad/s
    c_mlin: float
    turbine_eff_smooth: float  # 1: smooth c_m over the band c_m_band, 0: the published fit
    c_m_band: float  # rad/s, half-width of the smooth c_m transition (beyond c_m2 and w_tlin)
    K_t: float
    c_f1: float
    c_f2: float
    c_vgt1: float
    c_vgt2: float
    eta_tmmax: float
    tau_vgt: float  # s
    tau_dvgt: float  # s, transport delay
    # compressor
    R_c: float  # m
    c_psi2: float
    c_phi2: float
    c_wpsi1: float  # (rad/s)^-2
    c_wpsi2: float  # (rad/s)^-1
    c_wpsi3: float
    c_wphi1: float
    c_wphi2: float
    c_wphi3: float
    Q_c11: float
    Q_c12: float
    Q_c22: float
    eta_cmax: float
    W_copt: float  # kg/s
    pi_copt: float
    c_pi: float
    # turbo shaft
    J_t: float  # kg m^2
    # wall temperatures (Case I algebraic, Case II states)
    UA_e: float  # W/K, exhaust gas to exhaust-side wall
    UA_o: float  # W/K, exhaust-side wall to ambient
    C_e: float  # J/K, exhaust-side wall heat capacity
    T_cool: float  # K, coolant
    beta_cyl: float  # share of fuel power reaching the cylinder wall
    R_cyl: float  # K/W, cylinder wall to coolant
    g_cyl: float  # exhaust temperature drop per K of cold cylinder wall
    tau_cyl: float  # s, cylinder wall time constant
    # operation
    fuel_density: float  # mg/mm^3, to turn mm^3/stroke into mg/stroke
    # mean-piston-speed similarity: the speed argument of the friction and volumetric-efficiency
    # fits is n_e * piston_speed_scale (the stroke ratio of geometrically similar cylinders,
    # (per-cylinder volume ratio)^(1/3))
    piston_speed_scale: float

    def to_vector(self) -> np.ndarray:
        """The vector the compiled kernels read, (model.N_PARAMS,): the fields in
        model.PARAM_NAMES order, then the constant powers model.DERIVED_NAMES."""
        from airpath.engine.model import PARAM_NAMES, kernel_parameters

        return kernel_parameters(
            np.array([getattr(self, name) for name in PARAM_NAMES], dtype=np.float64))

    def with_overrides(
        self, overrides: dict[str, float], source: str = "overrides"
    ) -> EngineParams:
        names = {f.name for f in fields(self)}
        for key in overrides:
            if key not in names:
                raise InputError(source, key, f"an engine parameter name (one of {sorted(names)})")
        return replace(self, **{k: float(v) for k, v in overrides.items()}).validated(source)

    def validated(self, source: str = "engine parameters") -> EngineParams:
        """Check every value against its physical range; InputError names the first bad one."""
        for name, (lo, hi) in PHYSICAL_RANGES.items():
            v = getattr(self, name)
            if not (math.isfinite(v) and lo <= v <= hi):
                raise InputError(source, name, f"a value in [{lo:g}, {hi:g}]", v)
        if self.turbine_eff_smooth not in (0.0, 1.0):
            raise InputError(source, "turbine_eff_smooth", "1 (smooth) or 0 (published)",
                             self.turbine_eff_smooth)
        if not self.w_tlin > self.c_m2:
            raise InputError(source, "w_tlin", f"a speed above c_m2 ({self.c_m2:g} rad/s)",
                             self.w_tlin)
        return self

    @property
    def turbine_efficiency(self) -> str:
        """'smooth' or 'published' (the c_m form the plant uses)."""
        return "smooth" if self.turbine_eff_smooth == 1.0 else "published"

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_config(cls, section: dict, base_dir: str | Path = ".") -> EngineParams:
        """From the workflow's ``engine`` config section (already schema-checked); its
        parameters_file is read relative to base_dir."""
        return _from_engine_section(section, base_dir)

    @property
    def exhaust_wall_conductance(self) -> float:
        """Series conductance gas -> wall -> ambient [W/K]; equals the published pipe UA."""
        return 1.0 / (1.0 / self.UA_e + 1.0 / self.UA_o)


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(EngineParams))

# Physical ranges: generous, but they catch unit mistakes (bar for Pa, litres for m^3) and signs.
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {
    "c_pa": (900.0, 1200.0),
    "c_pe": (1000.0, 1500.0),
    "R_a": (250.0, 320.0),
    "R_e": (250.0, 320.0),
    "c_va": (600.0, 900.0),
    "gamma_a": (1.2, 1.45),
    "gamma_e": (1.15, 1.45),
    "gamma_c": (1.15, 1.45),
    "T_amb": (230.0, 330.0),
    "p_amb": (6.0e4, 1.1e5),
    "T_im": (250.0, 400.0),
    "V_im": (1e-3, 0.1),
    "V_em": (1e-3, 0.1),
    "r_c": (10.0, 25.0),
    "V_d": (5e-4, 0.03),
    "q_HV": (3.0e7, 5.0e7),
    "AFs": (13.0, 16.0),
    "n_cyl": (1.0, 16.0),
    "X_Oc": (0.2, 0.25),
    "eta_sc": (0.5, 2.0),
    "eta_igch": (0.3, 0.9),
    "A_egrmax": (1e-5, 5e-3),
    "Pi_egropt": (0.1, 0.95),
    "K_egr": (1.0, 3.0),
    "tau_egr1": (1e-3, 2.0),
    "tau_egr2": (1e-3, 2.0),
    "tau_degr": (0.0, 0.5),
    "A_vgtmax": (1e-5, 5e-3),
    "R_t": (0.005, 0.2),
    "BSR_opt": (0.3, 1.5),
    "c_m_band": (1.0, 2000.0),
    "K_t": (1.0, 5.0),
    "eta_tmmax": (0.3, 0.95),
    "tau_vgt": (1e-3, 2.0),
    "tau_dvgt": (0.0, 0.5),
    "R_c": (0.005, 0.2),
    "eta_cmax": (0.3, 0.95),
    "W_copt": (1e-3, 5.0),
    "c_pi": (0.05, 1.0),
    "J_t": (1e-7, 1e-2),
    "UA_e": (1.0, 1e4),
    "UA_o": (0.1, 1e4),
    "C_e": (1.0, 1e7),
    "T_cool": (280.0, 420.0),
    "beta_cyl": (0.0, 0.5),
    "R_cyl": (0.0, 0.1),
    "g_cyl": (0.0, 2.0),
    "tau_cyl": (0.1, 1e4),
    "fuel_density": (0.6, 1.0),
    "piston_speed_scale": (0.3, 2.0),
}


def read_published_parameters(path: str | Path) -> dict[str, float | list[float]]:
    """Read the published parameter CSV (name,index,value; vectors row-major by index)."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "<file>", "the published parameter CSV", "missing")
    out: dict[str, dict[int, float]] = {}
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames != ["name", "index", "value"]:
            raise InputError(path, "header", "name,index,value", reader.fieldnames)
        for row_no, row in enumerate(reader, start=2):
            try:
                value = float(row["value"])
            except (TypeError, ValueError) as exc:
                raise InputError(
                    path, f"value (line {row_no}, {row['name']})", "a number", row["value"]
                ) from exc
            idx = int(row["index"]) if row["index"] not in ("", None) else -1
            out.setdefault(row["name"], {})[idx] = value
    result: dict[str, float | list[float]] = {}
    for name, entries in out.items():
        if list(entries) == [-1]:
            result[name] = entries[-1]
        else:
            result[name] = [entries[i] for i in sorted(entries)]
    return result


@dataclass(frozen=True)
class ThermalSpec:
    """Wall-temperature model (design estimates): values as in config ``engine.thermal``."""

    UA_e_W_per_K: float = 104.6
    UA_o_W_per_K: float = 41.8
    C_e_J_per_K: float = 3500.0
    T_cool_K: float = 363.0
    beta: float = 0.15
    R_cyl_K_per_W: float = 3.0e-3
    g_cyl: float = 0.3
    tau_cyl_s: float = 10.0


def build_params(
    published: dict[str, float | list[float]],
    displacement_l: float = 4.5,
    n_cyl: int = 4,
    rated_speed_rpm: float = 2800.0,
    thermal: ThermalSpec | None = None,
    fuel_density_mg_per_mm3: float = 0.83,
    overrides: dict[str, float] | None = None,
    source: str = "engine",
    turbine_efficiency: str = "smooth",
) -> EngineParams:
    """Rescale the published 13 L set to ``displacement_l`` and ``n_cyl``.

    Volume scale k_v = V_d / 12.74 L on displacement and manifold volumes; flow scale
    k_f = (V_d n_rated) / (12.74 L * 2000 rpm) on the valve and turbine areas, turbomachinery
    radii R ~ sqrt(k_f) (equal tip speed, so turbo speeds scale by s = 1/sqrt(k_f): the speed
    polynomials, c_m2 and w_tlin follow, and c_m1 becomes c_m1 s^(-c_m3) so that c_m(w_t) is the
    published curve with its speed axis stretched by s, continuous at w_tlin as published), the
    compressor's optimal flow W_copt ~ k_f (Q_c rescaled to keep the efficiency map in the same
    place) and the inertia J_t ~ k_f^2.5 (geometric similarity). The friction and
    volumetric-efficiency fits are functions of speed standing in for mean piston speed;
    geometrically similar cylinders have their stroke scaled by the cube root of the
    per-cylinder volume ratio, (k_v n_cyl,published / n_cyl)^(1/3), so their speed argument is
    n_e times that (without it the 13 L engine's friction, extrapolated to 2800 rpm, would be an
    FMEP of 6.3 bar).

    ``turbine_efficiency``: "smooth" (default) spreads the published fit's near-step of c_m at
    c_m2 over a band of half-width C_M_BAND_FRACTION c_m2 (a documented deviation, see
    docs/turbine-efficiency-smoothing.md); "published" keeps the fit as published.
    """
    p = published
    if displacement_l <= 0 or rated_speed_rpm <= 0 or n_cyl < 1:
        raise InputError(source, "displacement_l/rated_speed_rpm/n_cyl", "positive values")
    if turbine_efficiency not in TURBINE_EFFICIENCY_MODES:
        raise InputError(source, "turbine_efficiency", f"one of {list(TURBINE_EFFICIENCY_MODES)}",
                         turbine_efficiency)
    k_v = displacement_l / PUBLISHED_DISPLACEMENT_L
    k_f = (
        displacement_l
        * rated_speed_rpm
        / (PUBLISHED_DISPLACEMENT_L * PUBLISHED_REFERENCE_SPEED_RPM)
    )
    s = 1.0 / math.sqrt(k_f)
    th = thermal or ThermalSpec()

    def scalar(name: str) -> float:
        if name not in p:
            raise InputError(source, name, "a published parameter", "missing")
        return float(p[name])  # type: ignore[arg-type]

    def vec(name: str, n: int) -> list[float]:
        v = p.get(name)
        if not isinstance(v, list) or len(v) != n:
            raise InputError(source, name, f"a published vector of {n} values", v)
        return v

    c_wpsi, c_wphi = vec("c_wpsiVec", 3), vec("c_wphiVec", 3)
    c_m, q_c, c_vol = vec("c_mVec", 3), vec("Q_c", 4), vec("c_volVec", 3)
    n_cyl_published = scalar("n_cyl")
    c_fr, c_egr = vec("c_fricVec", 3), vec("c_egr", 3)
    params = EngineParams(
        c_pa=scalar("c_pa"),
        c_pe=scalar("c_pe"),
        R_a=scalar("R_a"),
        R_e=scalar("R_e"),
        c_va=scalar("c_va"),
        gamma_a=scalar("gamma_a"),
        gamma_e=scalar("gamma_e"),
        gamma_c=scalar("gamma_c"),
        T_amb=scalar("T_amb"),
        p_amb=scalar("p_amb"),
        T_im=scalar("T_im"),
        V_im=scalar("V_im") * k_v,
        V_em=scalar("V_em") * k_v,
        r_c=scalar("r_c"),
        V_d=scalar("V_d") * k_v,
        q_HV=scalar("q_HV"),
        AFs=scalar("AFs"),
        n_cyl=float(n_cyl),
        X_Oc=scalar("X_Oc"),
        c_vol1=c_vol[0],
        c_vol2=c_vol[1],
        c_vol3=c_vol[2],
        eta_sc=scalar("eta_sc"),
        x_cv=scalar("x_cv"),
        eta_igch=scalar("eta_igch"),
        c_fr1=c_fr[0],
        c_fr2=c_fr[1],
        c_fr3=c_fr[2],
        A_egrmax=scalar("A_egrmax") * k_f,
        c_egr1=c_egr[0],
        c_egr2=c_egr[1],
        c_egr3=c_egr[2],
        Pi_egropt=scalar("PI_egropt"),
        K_egr=scalar("K_egr"),
        tau_egr1=scalar("tau_egr1"),
        tau_egr2=scalar("tau_egr2"),
        tau_degr=scalar("tau_degr"),
        A_vgtmax=scalar("A_vgtmax") * k_f,
        R_t=scalar("R_t") * math.sqrt(k_f),
        BSR_opt=scalar("BSR_opt"),
        c_m1=c_m[0] * s ** (-c_m[2]),
        c_m2=c_m[1] * s,
        c_m3=c_m[2],
        w_tlin=scalar("w_tlin") * s,
        c_mlin=scalar("c_mlin"),
        turbine_eff_smooth=1.0 if turbine_efficiency == "smooth" else 0.0,
        c_m_band=C_M_BAND_FRACTION * c_m[1] * s,
        K_t=scalar("K_t"),
        c_f1=scalar("c_f1"),
        c_f2=scalar("c_f2"),
        c_vgt1=scalar("c_vgt1"),
        c_vgt2=scalar("c_vgt2"),
        eta_tmmax=scalar("eta_tmmax"),
        tau_vgt=scalar("tau_vgt"),
        tau_dvgt=scalar("tau_dvgt"),
        R_c=scalar("R_c") * math.sqrt(k_f),
        c_psi2=scalar("c_psi2"),
        c_phi2=scalar("c_phi2"),
        c_wpsi1=c_wpsi[0] / s**2,
        c_wpsi2=c_wpsi[1] / s,
        c_wpsi3=c_wpsi[2],
        c_wphi1=c_wphi[0] / s**2,
        c_wphi2=c_wphi[1] / s,
        c_wphi3=c_wphi[2],
        Q_c11=q_c[0] / k_f**2,
        Q_c12=q_c[1] / k_f,
        Q_c22=q_c[3],
        eta_cmax=scalar("eta_cmax"),
        W_copt=scalar("w_copt") * k_f,
        pi_copt=scalar("pi_copt"),
        c_pi=scalar("c_pi"),
        J_t=scalar("J_t") * k_f**2.5,
        UA_e=th.UA_e_W_per_K,
        UA_o=th.UA_o_W_per_K,
        C_e=th.C_e_J_per_K,
        T_cool=th.T_cool_K,
        beta_cyl=th.beta,
        R_cyl=th.R_cyl_K_per_W,
        g_cyl=th.g_cyl,
        tau_cyl=th.tau_cyl_s,
        fuel_density=fuel_density_mg_per_mm3,
        piston_speed_scale=(k_v * n_cyl_published / n_cyl) ** (1.0 / 3.0),
    ).validated(source)
    if overrides:
        params = params.with_overrides(overrides, source=f"{source}.overrides")
    return params


def published_pipe_conductance(published: dict, k_f: float) -> float:
    """The published exhaust-pipe UA = h_tot pi d l n [W/K], times the flow scale."""
    return (
        float(published["h_tot"])
        * math.pi
        * float(published["d_pipe"])
        * float(published["l_pipe"])
        * float(published["n_pipe"])
        * k_f
    )


def _from_engine_section(section: dict, base_dir: str | Path = ".") -> EngineParams:
    """EngineParams.from_config's work (the section already schema-checked)."""
    path = Path(base_dir) / section["parameters_file"]
    thermal = ThermalSpec(**section.get("thermal", {}))
    return build_params(
        read_published_parameters(path),
        displacement_l=section["displacement_l"],
        n_cyl=section["n_cyl"],
        rated_speed_rpm=section["rated_speed_rpm"],
        thermal=thermal,
        fuel_density_mg_per_mm3=section["fuel_density_mg_per_mm3"],
        overrides=section.get("overrides") or None,
        source="config: engine",
        turbine_efficiency=section.get("turbine_efficiency", "smooth"),
    )
