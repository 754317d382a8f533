"""Build the reference FMU: the built-in engine as an FMI 2.0 co-simulation FMU (pythonfmu).

    python -m airpath.fmu.reference [--config config/config.yaml] [--out fmu/airpath_engine.fmu]

The engine's parameters are those of the config's ``engine`` section, frozen into the FMU at
build time (a resource, engine_params.json); the FMU then is that engine, whatever the config
says later. It needs the airpath package where it runs (its model script imports it).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from airpath.engine.params import EngineParams
from airpath.fmu import reference_slave

DEFAULT_FMU = Path("fmu/airpath_engine.fmu")


def build_reference_fmu(params: EngineParams, dest: str | Path) -> Path:
    """Write the reference FMU of ``params`` to ``dest`` (atomically) and return its path."""
    from pythonfmu.builder import FmuBuilder

    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="airpath_fmu_") as tmp:
        tmp = Path(tmp)
        pfile = tmp / reference_slave.PARAMS_FILE
        pfile.write_text(json.dumps(params.as_dict(), indent=1))
        built = FmuBuilder.build_FMU(reference_slave.__file__, dest=tmp / "out.fmu",
                                     project_files=[pfile], canGetAndSetFMUstate=True,
                                     canSerializeFMUstate=True)
        part = dest.with_name(dest.name + ".part")
        os.replace(built, part)
        os.replace(part, dest)
    return dest


def main(argv: list[str] | None = None) -> Path:
    import yaml

    from airpath.engine.params import EngineParams
    from airpath.errors import InputError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="config/config.yaml",
                    help="the config whose engine section the FMU freezes")
    ap.add_argument("--out", default=str(DEFAULT_FMU), help="the FMU file to write")
    ap.add_argument("--base-dir", default=".", help="the folder the config's paths start from")
    args = ap.parse_args(argv)
    doc = yaml.safe_load(Path(args.config).read_text())
    section = doc.get("engine") if isinstance(doc, dict) else None
    if not isinstance(section, dict):
        raise InputError(args.config, "engine", "a mapping (the engine section)",
                         type(section).__name__)
    out = build_reference_fmu(EngineParams.from_config(section, args.base_dir), args.out)
    print(f"reference FMU of {args.config}'s engine: {out}")
    return out


if __name__ == "__main__":
    main()
