"""Atomic, validated table I/O (Parquet through pyarrow, CSV for the study's tables)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from airpath.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic_target(path: str | os.PathLike) -> tuple[Path, Path]:
    """A temporary file beside ``path`` (same file system, so os.replace is atomic), with the
    permissions a plainly created file would get (mkstemp alone makes it owner-only)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())
    return path, Path(tmp)


def write_parquet(df: pd.DataFrame, path: str | os.PathLike, metadata: dict | None = None) -> None:
    """Write ``df`` to ``path`` atomically (temp file + rename), so a killed job leaves no
    half-written artefact. ``metadata`` (str -> str) lands in the Parquet schema metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path, tmp = _atomic_target(path)
    try:
        table = pa.Table.from_pandas(df, preserve_index=False)
        if metadata:
            merged = dict(table.schema.metadata or {})
            merged.update({str(k).encode(): str(v).encode() for k, v in metadata.items()})
            table = table.replace_schema_metadata(merged)
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(text: str, path: str | os.PathLike) -> None:
    """Write a text file (UTF-8) atomically."""
    path, tmp = _atomic_target(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_csv(df: pd.DataFrame, path: str | os.PathLike, float_format: str = "%.6g") -> None:
    """Write a table as CSV atomically."""
    path, tmp = _atomic_target(path)
    try:
        df.to_csv(tmp, index=False, float_format=float_format)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def read_parquet(
    path: str | os.PathLike,
    required: Iterable[str] = (),
    finite: Iterable[str] | None = None,
) -> pd.DataFrame:
    """Read a Parquet table and check that the ``required`` columns exist and that the
    ``finite`` columns (default: the required ones) hold no NaN or inf."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "<file>", "an existing Parquet file", "missing")
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a corrupt file
        raise InputError(path, "<file>", "a readable Parquet file", str(exc)) from exc
    required = list(required)
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise InputError(path, missing[0], f"column present (have {list(df.columns)})", "missing")
    for col in required if finite is None else finite:
        values = df[col].to_numpy()
        if values.dtype.kind in "fc" and not np.all(np.isfinite(values)):
            raise InputError(path, col, "finite values only", "NaN or inf")
    return df


def read_parquet_metadata(path: str | os.PathLike) -> dict[str, str]:
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return {k.decode(): v.decode() for k, v in meta.items() if not k.startswith(b"pandas")}
