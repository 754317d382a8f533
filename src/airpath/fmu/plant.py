"""An FMI 2.0 co-simulation FMU as the plant (FMPy, in process): the built-in Plant's interface.

One FMU instance per engine of a batch (FMUs do not batch), stepped one communication step at
a time with the inputs held. Outputs come back in the built-in plant's output vector (NY,), SI
units (model.OUT); outputs the mapping leaves out are NaN. A black box gives no state vector:
a run starts at an operating point by simulation to a settled state (FmuSpec.settle), and a
state is copied through the FMU's own state serialisation (canSerializeFMUstate).

Faults stop the run with FmuError naming the FMU, the simulated time and the variable: an FMI
call that fails, a non-finite output, a model slower than ``min_real_time_factor`` x real
time (timed after the first simulated second).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from airpath.engine.model import NY, OUT
from airpath.errors import InputError
from airpath.fmu.binaries import extracted, loaded
from airpath.fmu.spec import INPUT_SIGNALS, OUTPUT_SIGNALS, FmuSpec, check_description
from airpath.units import vgt_closed_to_open_pct

# the slowness check starts after this much simulated time (start-up costs do not count) and
# judges the real-time factor once it has timed SLOWNESS_WINDOW_S more
SLOWNESS_AFTER_S = 1.0
SLOWNESS_WINDOW_S = 1.0
SETTLE_SIGNALS = ("p_im_bar", "x_egr")


class FmuError(RuntimeError):
    """The FMU failed: the message names the FMU file, the simulated time and the variable."""


@dataclass
class _Instance:
    """One FMU instance: its clock t_s [s] (continuous: FMI's communication points only
    increase), the clock at the start of the present run t0_s, and the wall time spent
    stepping since then."""

    fmu: object
    t_s: float = 0.0
    t0_s: float = 0.0
    wall_s: float = 0.0
    closed: bool = False
    failed: bool = False     # an FMI call returned an error: only freeing is allowed then
    u: list | None = None    # the inputs last set (FMU units)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self.failed:
                # left to the process's end: pythonfmu 0.7 crashes the process when an
                # instance is terminated or freed after an error
                return
            try:
                self.fmu.terminate()
                self.fmu.freeInstance()
            except Exception:
                pass

    def __del__(self):
        self.close()


@dataclass
class FmuState:
    """The plant state of a batch: one FMU instance per engine, each at its own time."""

    plant: FmuPlant
    instances: list[_Instance] = field(default_factory=list)

    @property
    def n_engines(self) -> int:
        return len(self.instances)

    def copy(self) -> FmuState:
        return FmuState(self.plant, [self.plant._clone(i) for i in self.instances])


class FmuPlant:
    """The FMU of one thermal case (``transient``: Case II) stepped every ``dt_s`` [s].

    ``substeps`` is accepted for the built-in plant's signature and ignored: the FMU integrates
    with its own solver; dt_s must be a whole number of the FMU's communication steps.
    """

    black_box = True

    def __init__(self, spec: FmuSpec, transient: bool, dt_s: float = 0.02, substeps: int = 4):
        self.spec = spec
        self.transient = bool(transient)
        self.dt_s = float(dt_s)
        self.substeps = int(substeps)
        self.path = spec.file(self.transient)
        self.name = self.path.name
        ratio = self.dt_s / spec.step_size_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise FmuError(f"{self.path}: the study's period {self.dt_s:g} s is not a whole "
                           f"number of the FMU's step_size_s {spec.step_size_s:g} s")
        self.n_comm = int(round(ratio))
        # the description extracted once per process, checked as the config check does
        md, _ = extracted(self.path)
        check_description(spec, "II" if self.transient else "I", md)
        self.md = md
        by_name = {v.name: v for v in md.modelVariables}
        self._in_vr = [by_name[spec.variables[s].name].valueReference for s in INPUT_SIGNALS]
        self._in_scale = np.array([spec.variables[s].scale for s in INPUT_SIGNALS])
        self._in_offset = np.array([spec.variables[s].offset for s in INPUT_SIGNALS])
        self._outs = spec.outputs
        self._out_vr = [by_name[spec.variables[s].name].valueReference for s in self._outs]
        self._out_scale = np.array([spec.variables[s].scale for s in self._outs])
        self._out_offset = np.array([spec.variables[s].offset for s in self._outs])
        self._out_index = np.array([OUT[OUTPUT_SIGNALS[s][0]] for s in self._outs])
        self._out_factor = np.array([OUTPUT_SIGNALS[s][1] for s in self._outs])
        self._vgt_act = self._outs.index("u_vgt_act_pct") if "u_vgt_act_pct" in self._outs else -1
        self._by_name = by_name
        self._serialize = bool(getattr(md.coSimulation, "canSerializeFMUstate", False)
                               and getattr(md.coSimulation, "canGetAndSetFMUstate", False))
        self._starts: dict[tuple, tuple[bytes, float]] = {}
        self._readers: dict = {}
        self._count = 0

    # -- instances ----------------------------------------------------------------------------
    def _where(self, inst: _Instance | None = None) -> str:
        t = ("" if inst is None else
             f" at t = {inst.t_s:.3f} s (FMU time; {inst.t_s - inst.t0_s:.3f} s into the run)")
        return f"FMU {self.path}{t}"

    def _new_instance(self, start: dict[str, float] | None = None) -> _Instance:
        from fmpy.fmi2 import FMU2Slave

        md, unzip = extracted(self.path)
        self._count += 1
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                        modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"airpath{self._count}")
        loaded(fmu.dll._name)
        inst = _Instance(fmu)
        try:
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0, tolerance=self.spec.tolerance)
            values = dict(self.spec.parameters)
            if self.spec.case_parameter is not None:
                values[self.spec.case_parameter["name"]] = self.spec.case_value(self.transient)
            for s, var in self.spec.start.items():
                if start is not None and s in start:
                    values[var.name] = (start[s] - var.offset) / var.scale
            self._set_values(fmu, values)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
        except FmuError:
            raise
        except Exception as e:
            inst.failed = True
            raise FmuError(f"{self._where(inst)}: initialisation failed ({e})") from None
        return inst

    def _set_values(self, fmu, values: dict) -> None:
        for name, v in values.items():
            var = self._by_name[name]
            if var.type == "Boolean":
                fmu.setBoolean([var.valueReference], [bool(v)])
            elif var.type in ("Integer", "Enumeration"):
                fmu.setInteger([var.valueReference], [int(v)])
            else:
                fmu.setReal([var.valueReference], [float(v)])

    def _clone(self, inst: _Instance) -> _Instance:
        if not self._serialize:
            raise FmuError(f"{self._where(inst)}: copying a state needs canGetAndSetFMUstate "
                           "and canSerializeFMUstate")
        new = self._new_instance()
        self._restore(new, self._snapshot(inst), inst.t_s)
        new.t0_s = inst.t0_s
        return new

    def _snapshot(self, inst: _Instance) -> bytes:
        st = inst.fmu.getFMUstate()
        try:
            return bytes(inst.fmu.serializeFMUstate(st))
        finally:
            inst.fmu.freeFMUstate(st)

    def _restore(self, inst: _Instance, blob: bytes, t_s: float) -> None:
        st = inst.fmu.deSerializeFMUstate(bytes(blob))
        inst.fmu.setFMUstate(st)
        inst.fmu.freeFMUstate(st)
        inst.t_s = t_s

    # -- running ------------------------------------------------------------------------------
    def _inputs(self, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct) -> list[float]:
        u = (np.array([speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct], float)
             - self._in_offset) / self._in_scale
        return u.tolist()

    def _reader(self, signals: tuple[str, ...] | None):
        """(value references, scales, offsets, output indices, factors, names, VGT position)
        of the mapped outputs among ``signals`` (None: every mapped output)."""
        key = signals
        if key not in self._readers:
            keep = [i for i, s in enumerate(self._outs) if signals is None or s in signals]
            names = tuple(self._outs[i] for i in keep)
            self._readers[key] = (
                [self._out_vr[i] for i in keep], self._out_scale[keep], self._out_offset[keep],
                self._out_index[keep], self._out_factor[keep], names,
                names.index("u_vgt_act_pct") if "u_vgt_act_pct" in names else -1)
        return self._readers[key]

    def _read(self, inst: _Instance, y: np.ndarray,
              signals: tuple[str, ...] | None = None) -> np.ndarray:
        vr, scale, offset, index, factor, names, vgt = self._reader(signals)
        try:
            v = np.asarray(inst.fmu.getReal(vr), float)
        except Exception as e:
            inst.failed = True
            raise FmuError(f"{self._where(inst)}: fmi2GetReal failed ({e})") from None
        study = v * scale + offset
        bad = ~np.isfinite(study)
        if bad.any():
            s = names[int(np.argmax(bad))]
            raise FmuError(f"{self._where(inst)}: output {s} (FMU variable "
                           f"'{self.spec.variables[s].name}') is not finite: {study[bad][0]}")
        y.fill(np.nan)
        si = study * factor
        if vgt >= 0:
            si[vgt] = vgt_closed_to_open_pct(study[vgt])
        y[index] = si
        return y

    def _advance(self, inst: _Instance, u: list[float] | None) -> None:
        """One period: the inputs ``u`` (FMU units; None: as last set) held over its
        communication steps."""
        fmu = inst.fmu
        h = self.spec.step_size_s
        t0 = time.perf_counter()
        for i in range(self.n_comm):
            try:
                if u is not None and i == 0:   # inputs hold until set again
                    fmu.setReal(self._in_vr, u)
                    inst.u = u
                fmu.doStep(currentCommunicationPoint=inst.t_s, communicationStepSize=h)
            except Exception as e:
                inst.t_s += h
                inst.failed = True
                raise FmuError(f"{self._where(inst)}: fmi2DoStep to this time failed "
                               f"({e})") from None
            inst.t_s += h
        run_s = inst.t_s - inst.t0_s
        if run_s <= SLOWNESS_AFTER_S:
            return   # start-up (loading, compiling) does not count
        inst.wall_s += time.perf_counter() - t0
        timed_s = run_s - SLOWNESS_AFTER_S
        if timed_s >= SLOWNESS_WINDOW_S and inst.wall_s > 0:
            rtf = timed_s / inst.wall_s
            if rtf < self.spec.min_real_time_factor:
                raise FmuError(f"{self._where(inst)}: {rtf:.3g} x real time, slower than "
                               f"min_real_time_factor {self.spec.min_real_time_factor:g} "
                               f"(variable: the whole step)")

    def _set_inputs(self, inst: _Instance, u: list[float]) -> None:
        inst.u = u
        try:
            inst.fmu.setReal(self._in_vr, u)
        except Exception as e:
            inst.failed = True
            raise FmuError(f"{self._where(inst)}: fmi2SetReal failed ({e})") from None

    def start(self, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct) -> FmuState:
        """Instances settled at each operating point (arrays (n,) or scalars), inputs held,
        until FmuSpec.settle holds; a settled state is kept and reused for the same point."""
        speed = np.atleast_1d(np.asarray(speed_rpm, float))
        n = speed.size
        cols = [np.broadcast_to(np.asarray(a, float), (n,)) for a in
                (fuel_mm3, u_egr_pct, u_vgt_pct)]
        state = FmuState(self)
        for i in range(n):
            op = (float(speed[i]), float(cols[0][i]), float(cols[1][i]), float(cols[2][i]))
            state.instances.append(self._started(op))
        return state

    def _started(self, op: tuple) -> _Instance:
        inst = self._new_instance(dict(zip(INPUT_SIGNALS, op, strict=True)))
        if op in self._starts:
            blob, t_s = self._starts[op]
            self._restore(inst, blob, t_s)
        else:
            self.settle(inst, op)
            if self._serialize:
                self._starts[op] = (self._snapshot(inst), inst.t_s)
        inst.t0_s = inst.t_s  # the run starts at the settled state
        inst.wall_s = 0.0
        return inst

    def settle(self, inst: _Instance, op: tuple) -> float:
        """Hold the inputs at ``op`` until settled; returns the simulated settling time [s]."""
        cfg = self.spec.settle
        u = self._inputs(*op)
        y = np.empty(NY)
        per_window = max(1, int(round(cfg.window_s / self.dt_s)))
        t = 0.0
        self._set_inputs(inst, u)
        prev = self._read(inst, y, SETTLE_SIGNALS)[[OUT["p_im_pa"], OUT["x_egr"]]].copy()
        while True:
            for _ in range(per_window):
                self._advance(inst, u)
            t += per_window * self.dt_s
            now = self._read(inst, y, SETTLE_SIGNALS)[[OUT["p_im_pa"], OUT["x_egr"]]].copy()
            dp = abs(now[0] - prev[0]) / max(abs(prev[0]), 1.0)
            dx = abs(now[1] - prev[1])
            if dp < cfg.p_im_rel and dx < cfg.x_egr_abs:
                return t
            if t >= cfg.max_s:
                raise FmuError(
                    f"{self._where(inst)}: not settled after {cfg.max_s:g} s at {op[0]:g} rpm, "
                    f"{op[1]:g} mm^3, EGR {op[2]:g} %, VGT {op[3]:g} % closed (variable p_im: "
                    f"{dp:.2e} relative per {cfg.window_s:g} s, x_egr: {dx:.2e})")
            prev = now

    def release(self, state: FmuState) -> None:
        """Free the FMU instances of ``state`` (they are freed when collected otherwise)."""
        for inst in state.instances:
            inst.close()

    def new_state(self, x0):
        raise FmuError(f"FMU {self.path}: a black-box plant has no state vector to start from; "
                       "start it at an operating point (Plant.start)")

    def outputs(self, state: FmuState, speed_rpm: float, fuel_mm3: float, engine: int = 0,
                y: np.ndarray | None = None, signals: tuple[str, ...] | None = None
                ) -> np.ndarray:
        """Outputs (NY,) of one engine now, with the present speed and fuel applied; only the
        study ``signals`` asked for are read (None: every mapped one), the rest are NaN."""
        y = np.empty(NY) if y is None else y
        inst = state.instances[engine]
        # the actuator inputs stay as last set; speed and fuel are those of this sample
        u = list(inst.u) if inst.u is not None else list(inst.fmu.getReal(self._in_vr))
        u[:2] = self._inputs(speed_rpm, fuel_mm3, 0.0, 0.0)[:2]
        if u != inst.u:
            self._set_inputs(inst, u)
        return self._read(inst, y, signals)

    def step(self, state: FmuState, speed_rpm: float, fuel_mm3: float, u_egr_pct: float,
             u_vgt_pct: float, engine: int = 0) -> None:
        """Advance one engine by one period with the inputs held."""
        self._advance(state.instances[engine],
                      self._inputs(speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct))

    def simulate(self, state: FmuState, speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct,
                 signals: tuple[str, ...] | None = None) -> np.ndarray:
        """As Plant.simulate: inputs (n_samples,) or (n_engines, n_samples), u_vgt % closed;
        returns outputs (n_engines, n_samples, NY) (``signals``: as in `outputs`) and advances
        ``state``."""
        n_eng = state.n_engines
        arrays = [np.atleast_2d(np.asarray(a, dtype=np.float64))
                  for a in (speed_rpm, fuel_mm3, u_egr_pct, u_vgt_pct)]
        n = max(a.shape[1] for a in arrays)
        speed, fuel, u_egr, u_vgt = (np.broadcast_to(a, (n_eng, n)) for a in arrays)
        for name, a in zip(INPUT_SIGNALS, (speed, fuel, u_egr, u_vgt), strict=True):
            if not np.all(np.isfinite(a)):
                raise InputError("plant inputs", name, "finite values")
        out = np.empty((n_eng, n, NY))
        for e, inst in enumerate(state.instances):
            fmu_u = ((np.stack([speed[e], fuel[e], u_egr[e], u_vgt[e]], axis=1)
                      - self._in_offset) / self._in_scale).tolist()
            for k in range(n):
                self._set_inputs(inst, fmu_u[k])
                self._read(inst, out[e, k], signals)
                self._advance(inst, None)
        return out

