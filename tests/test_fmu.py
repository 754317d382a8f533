"""The FMU plant: the reference FMU (the built-in engine exported with pythonfmu, run by FMPy)
against the built-in plant, the config checks against each FMU's modelDescription.xml, and the
faults that stop a run."""

import math
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from airpath.engine.model import OUT
from airpath.engine.params import EngineParams
from airpath.engine.plant import make_plant
from airpath.engine.simulate import Plant
from airpath.engine.steady_state import equilibrium
from airpath.engines import FmuEngine, engine_from_config
from airpath.errors import InputError
from airpath.fmu.plant import FmuError
from airpath.fmu.reference import build_reference_fmu
from airpath.fmu.spec import spec_from_config

ROOT = Path(__file__).resolve().parents[1]
OP = (1600.0, 50.0, 40.0, 50.0)   # speed rpm, fuel mm^3, EGR % open, VGT % closed


@pytest.fixture(scope="module")
def params():
    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    return EngineParams.from_config(cfg["engine"], ROOT)


@pytest.fixture(scope="module")
def fmu_file(params, tmp_path_factory):
    return build_reference_fmu(params, tmp_path_factory.mktemp("fmu") / "engine.fmu")


def example_section(path) -> dict:
    sec = yaml.safe_load((ROOT / "config/fmu_example.yaml").read_text())["plant"]["fmu"]
    sec["files"] = {"I": str(path), "II": str(path)}
    return sec


def engine_of(section: dict, **parameters) -> FmuEngine:
    section = {**section, "parameters": {**section.get("parameters", {}), **parameters}}
    return engine_from_config({}, {"kind": "fmu", "fmu": section})


def random_inputs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    hold = lambda lo, hi: np.repeat(rng.uniform(lo, hi, n // 25 + 1), 25)[:n]  # noqa: E731
    return hold(40, 60), hold(30, 50), hold(40, 60)   # fuel, EGR, VGT


@pytest.mark.parametrize("transient", [False, True])
def test_reference_fmu_reproduces_the_builtin_plant(params, fmu_file, transient):
    """Same integrator inside: the FMU's outputs equal the built-in plant's to rounding, in both
    thermal cases, from the same equilibrium and under the same random steps."""
    fp = make_plant(engine_of(example_section(fmu_file)), transient)
    bp = Plant(params, transient=transient)
    fuel, egr, vgt = random_inputs(500)
    yf = fp.simulate(fp.start(*OP), OP[0], fuel, egr, vgt)[0]
    yb = bp.simulate(bp.new_state(equilibrium(params, *OP).x), OP[0], fuel, egr, vgt)[0]
    for name in ("p_im_pa", "x_egr", "lambda", "torque_nm", "w_c_kg_s", "t_we_k",
                 "u_vgt_open_act_pct"):
        i = OUT[name]
        assert np.allclose(yf[:, i], yb[:, i], rtol=1e-9, atol=1e-9), name
    # the inputs moved the outputs (not a constant compared with a constant)
    assert np.ptp(yb[:, OUT["p_im_pa"]]) > 1e3
    # unmapped outputs are NaN, never invented
    assert np.isnan(yf[:, OUT["eta_c"]]).all()


def test_fmu_state_copy_continues_identically(fmu_file):
    plant = make_plant(engine_of(example_section(fmu_file)), True)
    fuel, egr, vgt = random_inputs(100, seed=3)
    st = plant.start(*OP)
    plant.simulate(st, OP[0], fuel, egr, vgt)
    twin = st.copy()
    a = plant.simulate(st, OP[0], fuel[::-1], egr, vgt)[0]
    b = plant.simulate(twin, OP[0], fuel[::-1], egr, vgt)[0]
    assert np.array_equal(a[:, OUT["p_im_pa"]], b[:, OUT["p_im_pa"]])


def test_fmu_equilibrium_is_the_settled_state(params, fmu_file):
    """By simulation to the settled state (FmuSpec.settle) the black box reaches the built-in
    exact equilibrium (p_im within 0.05 %, x_egr within 5e-4)."""
    eng = engine_of(example_section(fmu_file), initial_egr=60.0, initial_vgt=0.3)
    # started elsewhere (the initial_* parameters fixed away from the point): a real settle
    plant = make_plant(eng, False)
    plant.spec.start.clear()
    ss = eng.equilibrium(*OP)
    ref = equilibrium(params, *OP)
    assert math.isclose(ss.p_im_bar, ref.p_im_bar, rel_tol=5e-4)
    assert abs(ss.x_egr - ref.x_egr) < 5e-4
    assert np.isnan(ss.x).all()


# -- the config checks: every violation before any job, naming the file and the variable ------
def rewrite(fmu_file: Path, dest: Path, edit) -> Path:
    """A copy of the FMU with its modelDescription.xml edited by ``edit(text) -> text``."""
    with zipfile.ZipFile(fmu_file) as src, zipfile.ZipFile(dest, "w") as out:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            out.writestr(item, data)
    return dest


FMI1 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="Old" modelIdentifier="Old" guid="{x}"
 numberOfContinuousStates="0" numberOfEventIndicators="0">
<ModelVariables>
<ScalarVariable name="engine_speed" valueReference="0" causality="input"><Real start="1"/>
</ScalarVariable></ModelVariables>
<Implementation><CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone>
</Implementation></fmiModelDescription>"""


def test_an_fmi_1_fmu_is_rejected(fmu_file, tmp_path):
    bad = rewrite(fmu_file, tmp_path / "old.fmu", lambda _: FMI1)
    with pytest.raises(InputError, match=r"old\.fmu: field 'fmiVersion': expected FMI 2\.0"):
        engine_of(example_section(bad))


def test_a_model_exchange_only_fmu_is_rejected(fmu_file, tmp_path):
    def me_only(text):
        return re.sub(r"<CoSimulation ", "<ModelExchange ", text)

    bad = rewrite(fmu_file, tmp_path / "me.fmu", me_only)
    with pytest.raises(InputError, match=r"me\.fmu: field 'CoSimulation': expected an FMI 2\.0 "
                                         r"co-simulation FMU, got 'model exchange only'"):
        engine_of(example_section(bad))


@pytest.mark.parametrize("signal, variable, message", [
    # a mapped variable the FMU does not have
    ("x_egr", "intake_manifold.egr_fraction_typo",
     r"engine\.fmu: field 'intake_manifold\.egr_fraction_typo': expected a variable of the FMU "
     r"\(output x_egr\)"),
    # an input mapped to one of the FMU's outputs
    ("u_egr_pct", "engine.torque",
     r"engine\.fmu: field 'engine\.torque': expected causality input \(input u_egr_pct\), "
     r"got 'output'"),
])
def test_a_wrongly_mapped_variable_is_rejected(fmu_file, signal, variable, message):
    sec = example_section(fmu_file)
    sec["variables"][signal] = variable
    with pytest.raises(InputError, match=message):
        engine_of(sec)


def test_a_non_finite_start_value_is_rejected(fmu_file, tmp_path):
    def nan_start(text):
        return re.sub(r'(name="initial_fuel"[^>]*>\s*<Real start=")[^"]*"', r'\1nan"', text)

    bad = rewrite(fmu_file, tmp_path / "nan.fmu", nan_start)
    assert 'start="nan"' in zipfile.ZipFile(bad).read("modelDescription.xml").decode()
    with pytest.raises(InputError, match=r"nan\.fmu: field 'initial_fuel': expected a finite "
                                         r"start value"):
        engine_of(example_section(bad))
    # and a non-finite start value in the config
    with pytest.raises(InputError, match=r"parameters\.fault_time': expected a finite start"):
        engine_of(example_section(fmu_file), fault_time=float("nan"))


def test_check_config_reads_the_fmus_before_any_job(fmu_file, tmp_path):
    from airpath.config import check_config

    cfg = yaml.safe_load((ROOT / "config/config.yaml").read_text())
    sec = example_section(tmp_path / "absent.fmu")
    cfg["plant"] = {"kind": "fmu", "fmu": sec}
    with pytest.raises(InputError, match=r"absent\.fmu: field 'file': expected an FMU file"):
        check_config(cfg, source="test.yaml", base_dir=ROOT)
    cfg["plant"]["fmu"] = example_section(fmu_file)
    check_config(cfg, source="test.yaml", base_dir=ROOT)


# -- faults: the run stops with the FMU, the time and the variable named --------------------
def test_an_fmu_that_raises_stops_the_run_at_that_time(fmu_file):
    from airpath.closed_loop import run_closed_loop
    from airpath.control.base import FeedForwardOnly

    eng = engine_of(example_section(fmu_file), fault_kind=1, fault_time=3.0)
    n = 250
    traj = {"t_s": 0.02 * np.arange(n), "speed_rpm": np.full(n, OP[0]),
            "fuel_mm3": np.full(n, OP[1]), "p_im_trg_bar": np.full(n, 1.2),
            "x_egr_trg": np.full(n, 0.2), "u_egr_ff_pct": np.full(n, OP[2]),
            "u_vgt_ff_pct": np.full(n, OP[3])}
    import pandas as pd

    # the settle runs the FMU's clock 1 s first: the fault at FMU time 3 s is 2 s into the run
    with pytest.raises(FmuError, match=r"engine\.fmu at t = 3\.000 s \(FMU time; 2\.000 s into "
                                       r"the run\): fmi2DoStep to this time failed"):
        run_closed_loop(eng, pd.DataFrame(traj), FeedForwardOnly())


def test_a_non_finite_output_stops_the_run_naming_the_variable(fmu_file):
    eng = engine_of(example_section(fmu_file), fault_kind=2, fault_time=1.5)
    plant = make_plant(eng, True)
    st = plant.start(*OP)
    with pytest.raises(FmuError, match=r"output p_im_bar \(FMU variable 'intake_manifold\."
                                       r"pressure'\) is not finite"):
        plant.simulate(st, OP[0], np.full(100, OP[1]), OP[2], OP[3])


def test_a_model_far_slower_than_expected_stops_the_run(fmu_file):
    # 20 ms per 20 ms step: 1 x real time, below the example's min_real_time_factor 5
    eng = engine_of(example_section(fmu_file), fault_kind=3, fault_time=0.0, fault_delay=0.02)
    plant = make_plant(eng, True)
    with pytest.raises(FmuError, match=r"x real time, slower than min_real_time_factor 5"):
        plant.simulate(plant.start(*OP), OP[0], np.full(200, OP[1]), OP[2], OP[3])


def test_fmu_engine_copies_are_independent_files(fmu_file, tmp_path):
    """Two FMU files for the two cases (no case parameter needed)."""
    other = shutil.copy(fmu_file, tmp_path / "case_I.fmu")
    sec = example_section(fmu_file)
    sec["files"] = {"I": str(other), "II": str(fmu_file)}
    spec = spec_from_config(sec)
    assert spec.file(False).name == "case_I.fmu" and spec.file(True).name == "engine.fmu"


def test_builtin_start_is_the_exact_equilibrium(params):
    plant = make_plant(params, transient=True)
    st = plant.start([OP[0], 2000.0], [OP[1], 60.0], [OP[2], 30.0], [OP[3], 60.0])
    for i, op in enumerate([OP, (2000.0, 60.0, 30.0, 60.0)]):
        ref = plant.new_state(equilibrium(params, *op).x)
        assert np.array_equal(st.x[i], ref.x[0]) and np.array_equal(st.buf[i], ref.buf[0])


def test_the_report_names_the_plant_and_what_a_black_box_skips(fmu_file):
    from airpath.engines import BLACK_BOX_SKIPS
    from airpath.report.plant_note import plant_section

    builtin = plant_section({"engine": {}})
    assert "built-in mean-value engine" in builtin and "Not run" not in builtin
    fmu = plant_section({"plant": {"kind": "fmu", "fmu": example_section(fmu_file)}})
    assert "FMU plant" in fmu and str(fmu_file) in fmu
    assert all(k in fmu for k in BLACK_BOX_SKIPS)


def test_tip_in_out_verdicts_without_limits_are_the_spec():
    import pandas as pd

    from airpath.report.tables import tip_in_out_with_limits

    t = pd.DataFrame({"controller": ["mpc_A"] * 2, "direction": ["tip_in", "tip_out"],
                      **{f"{k}_{o}_{u}": [1.5, 3.0] for o in ("p_im", "x_egr")
                         for k, u in (("response_time", "s"),)},
                      **{f"overshoot_{o}_pct": [1.0, 1.0] for o in ("p_im", "x_egr")},
                      **{f"steady_state_error_{o}_pct": [1.0, 2.5] for o in ("p_im", "x_egr")}})
    out = tip_in_out_with_limits(t, None)
    assert out["response_time_p_im_limit_s"].isna().all()
    assert out["meets_spec_or_limit_p_im"].tolist() == [True, False]
    assert out["sse_ok_x_egr"].tolist() == [True, False]


@pytest.mark.slow
def test_a_failing_fmu_stops_its_job_and_leaves_no_partial_artefact(fmu_file, tmp_path):
    """The DAG on an FMU that raises at t = 3 s: the steady-state job (shorter runs) completes,
    the thermal step comparison stops with the FMU, the time and the call in its log and no
    output; the rerun plans the failed job, not the finished one."""
    import subprocess
    import sys

    results = tmp_path / "results"
    sec = example_section(fmu_file)
    sec["parameters"] = {"fault_kind": 1, "fault_time": 3.0}
    cfg = tmp_path / "fault.yaml"
    cfg.write_text(yaml.safe_dump({"results_dir": str(results),
                                   "plant": {"kind": "fmu", "fmu": sec}}))
    exe = Path(sys.executable).parent / "snakemake"
    target = results / "plant/step_thermal_comparison.parquet"
    # the target first: --configfile takes every argument after it
    args = [str(exe), str(target), "--cores", "2", "--workflow-profile", "none",
            "--configfile", str(ROOT / "config/ci.yaml"), str(cfg)]
    run = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    assert run.returncode != 0
    log = (results / "logs/plant/step_comparison.log").read_text()
    assert re.search(r"engine\.fmu at t = 3\.000 s \(FMU time; 2\.000 s into the run\): "
                     r"fmi2DoStep to this time failed", log), log[-2000:]
    assert (results / "plant/steady_state.parquet").is_file()
    assert not target.exists()
    assert not list((results / "plant").glob("*.part*")) and not list(
        (results / "plant").glob(".*step_thermal*"))
    plan = subprocess.run([*args[:2], "-n", *args[2:]], cwd=ROOT, capture_output=True,
                          text=True)
    assert plan.returncode == 0, plan.stderr[-2000:]
    assert "rule step_comparison:" in plan.stdout and "rule steady_state:" not in plan.stdout


EXIT_SCRIPT = """
import atexit, sys
from fmpy.fmi2 import FMU2Slave
import airpath.fmu.binaries as fb
if sys.argv[2] == "unreleased":   # the extraction folders still go, the binary's state stays
    atexit.unregister(fb.at_exit)
    atexit.register(fb.remove_extractions)
md, unzip = fb.extracted(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, instanceName="exit",
                modelIdentifier=md.coSimulation.modelIdentifier)
fb.loaded(fmu.dll._name)
fmu.instantiate()
fmu.terminate()
fmu.freeInstance()
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind (.ci/run installs it)")
def test_a_process_that_ran_a_pythonfmu_binary_exits_without_a_use_after_free(fmu_file,
                                                                               tmp_path):
    """pythonfmu 0.7's binary releases its state twice at exit (docs/fmu-pythonfmu-exit.md):
    under valgrind, the process that leaves it unreleased shows the invalid access in the
    binary's finalizePythonInterpreter; the same process with airpath's release at exit none."""
    import os
    import subprocess
    import sys

    script = tmp_path / "exit.py"
    script.write_text(EXIT_SCRIPT)
    env = {**os.environ, "PYTHONMALLOC": "malloc"}
    runs = {}
    for mode in ("released", "unreleased"):
        log = tmp_path / f"{mode}.valgrind"
        runs[mode] = (log, subprocess.Popen(
            ["valgrind", f"--log-file={log}", sys.executable, str(script), str(fmu_file), mode],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    found = {}
    for mode, (log, proc) in runs.items():
        out = proc.communicate(timeout=600)[0]
        assert proc.returncode == 0, out[-2000:]
        text = log.read_text()
        assert "ERROR SUMMARY" in text
        found[mode] = re.findall(r"Invalid (?:read|write)[^\n]*\n[^\n]*finalizePythonInterpreter",
                                 text)
    assert found["unreleased"], "valgrind saw no use-after-free: the check would not catch one"
    assert not found["released"], found["released"]
