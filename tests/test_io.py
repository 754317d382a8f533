"""Atomic, validated table I/O."""

import os

import numpy as np
import pandas as pd
import pytest

from airpath.errors import InputError
from airpath.io import read_parquet, write_csv, write_parquet, write_text


def test_writes_are_atomic_and_get_normal_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        df = pd.DataFrame({"a_bar": [1.0, 2.0]})
        write_parquet(df, tmp_path / "t.parquet", metadata={"unit": "bar"})
        write_csv(df, tmp_path / "t.csv")
        write_text("hello", tmp_path / "t.txt")
    finally:
        os.umask(old)
    for name in ("t.parquet", "t.csv", "t.txt"):
        assert (os.stat(tmp_path / name).st_mode & 0o777) == 0o644, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.parquet", "t.txt"]


def test_a_failed_write_keeps_the_previous_file(tmp_path):
    path = tmp_path / "t.parquet"
    write_parquet(pd.DataFrame({"a": [1.0]}), path)
    with pytest.raises(ValueError):  # pyarrow's ArrowInvalid: it cannot convert an object
        write_parquet(pd.DataFrame({"a": [object()]}), path)
    assert read_parquet(path)["a"].tolist() == [1.0]
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


def test_read_parquet_names_the_missing_or_bad_column(tmp_path):
    path = tmp_path / "t.parquet"
    write_parquet(pd.DataFrame({"p_im_bar": [1.0, np.nan]}), path)
    with pytest.raises(InputError, match="x_egr"):
        read_parquet(path, ["p_im_bar", "x_egr"])
    with pytest.raises(InputError, match="p_im_bar.*finite"):
        read_parquet(path, ["p_im_bar"])
    with pytest.raises(InputError, match="missing"):
        read_parquet(tmp_path / "none.parquet")
    (tmp_path / "bad.parquet").write_text("not parquet")
    with pytest.raises(InputError, match="readable Parquet"):
        read_parquet(tmp_path / "bad.parquet")
