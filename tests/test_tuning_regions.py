"""Six calibration regions: coverage, thresholds, nearest-node look-up, representatives."""

import numpy as np
import pandas as pd
import pytest

from airpath.errors import InputError
from airpath.regions import (
    RegionTable,
    RegionThresholds,
    assign_regions,
    region_at,
    representative_points,
)
from airpath.study import REGION_LABELS, REGION_NAMES, REGIONS

SPEEDS = np.linspace(800.0, 2800.0, 11)  # 11 x 9 grid as in the study
FUELS = np.linspace(10.0, 170.0, 9)
TH = RegionThresholds(speed_threshold_rpm=1700.0, fuel_threshold_mm3=90.0, x_egr_threshold=0.2)


def x_egr_field():
    S, F = np.meshgrid(SPEEDS, FUELS, indexing="ij")
    # EGR falls with load and speed, with a bump so some high-fuel nodes have high EGR too.
    return 0.35 - 0.0025 * F - 0.00004 * (S - 800.0) + 0.3 * (F > 140) * (S < 1200)


@pytest.fixture
def table():
    return RegionTable.from_grid(SPEEDS, FUELS, x_egr_field(), TH)


def test_every_node_gets_a_region_respecting_thresholds(table):
    reg = table.regions
    assert reg.shape == (11, 9)
    assert np.isin(reg, REGIONS).all()
    S, F = np.meshgrid(SPEEDS, FUELS, indexing="ij")
    X = x_egr_field()
    hs, hf, hx = S >= TH.speed_threshold_rpm, F >= TH.fuel_threshold_mm3, X >= TH.x_egr_threshold
    assert np.all((reg >= 4) == hs)
    assert np.all(np.isin(reg, (3, 6)) == hf)
    assert np.all(np.isin(reg, (2, 5)) == (~hf & hx))
    assert np.all(np.isin(reg, (1, 4)) == (~hf & ~hx))
    # The field does contain high-fuel high-EGR nodes: they go to the high-fuel region.
    assert np.any(hf & hx)
    assert np.all(reg[hf & hx & ~hs] == 3)
    assert set(np.unique(reg)) == set(REGIONS)


def test_assign_regions_table_of_all_combinations():
    s = [1000, 1000, 1000, 1000, 2000, 2000, 2000, 2000]
    f = [50, 50, 100, 100, 50, 50, 100, 100]
    x = [0.1, 0.3, 0.1, 0.3, 0.1, 0.3, 0.1, 0.3]
    assert assign_regions(s, f, x, TH).tolist() == [1, 2, 3, 3, 4, 5, 6, 6]
    # Exactly at a threshold counts as high.
    assert assign_regions(1700.0, 90.0, 0.2, TH) == 6
    assert assign_regions(1700.0, 89.9, 0.2, TH) == 5
    assert len(REGION_NAMES) == len(REGION_LABELS) == 6
    with pytest.raises(InputError):
        assign_regions([np.nan], [1.0], [0.1], TH)


def test_region_at_agrees_with_assignment_at_nodes(table):
    for i, s in enumerate(SPEEDS):
        for j, f in enumerate(FUELS):
            assert region_at(s, f, table) == table.regions[i, j]
    S, F = np.meshgrid(SPEEDS, FUELS, indexing="ij")
    assert np.array_equal(region_at(S, F, table), table.regions)


def test_region_at_nearest_node_off_grid(table):
    ds, df = SPEEDS[1] - SPEEDS[0], FUELS[1] - FUELS[0]
    assert table.nearest_index(SPEEDS[3] + 0.49 * ds, FUELS[2] - 0.49 * df) == (3, 2)
    assert table.nearest_index(SPEEDS[3] + 0.51 * ds, FUELS[2] - 0.51 * df) == (4, 1)
    assert table.nearest_index(SPEEDS[3] + 0.5 * ds, FUELS[2]) == (3, 2)  # tie -> lower node
    assert table.nearest_index(0.0, 1e4) == (0, 8)  # outside: the edge node
    rng = np.random.default_rng(3)
    s = rng.uniform(500.0, 3100.0, 500)
    f = rng.uniform(0.0, 200.0, 500)
    vec = region_at(s, f, table)
    assert vec.tolist() == [region_at(a, b, table) for a, b in zip(s, f, strict=True)]
    # Brute force nearest node (per-axis nearest is nearest under any axis scaling).
    for a, b, r in zip(s[:50], f[:50], vec[:50], strict=True):
        d = ((SPEEDS[:, None] - a) / 2000.0) ** 2 + ((FUELS[None, :] - b) / 160.0) ** 2
        i, j = np.unravel_index(np.argmin(d), d.shape)
        assert r == table.regions[i, j]


def test_representative_points(table):
    for region in REGIONS:
        nodes = np.argwhere(table.regions == region)
        pts = representative_points(table, region, n_points=3)
        assert pts == representative_points(table, region, n_points=3)  # deterministic
        assert len(pts) == min(3, len(nodes))
        assert len({(p.i_speed, p.j_fuel) for p in pts}) == len(pts)
        for p in pts:
            assert table.regions[p.i_speed, p.j_fuel] == region
            assert p.speed_rpm == SPEEDS[p.i_speed] and p.fuel_mm3 == FUELS[p.j_fuel]
        # The first is the node nearest the centroid in normalised coordinates.
        xy = np.column_stack([(SPEEDS[nodes[:, 0]] - SPEEDS[0]) / (SPEEDS[-1] - SPEEDS[0]),
                              (FUELS[nodes[:, 1]] - FUELS[0]) / (FUELS[-1] - FUELS[0])])
        d = np.sum((xy - xy.mean(axis=0)) ** 2, axis=1)
        first = pts[0]
        k = [tuple(n) for n in nodes].index((first.i_speed, first.j_fuel))
        assert d[k] == pytest.approx(d.min()) and first.role == "centroid"
    everything = representative_points(table, 1, n_points=1000)
    assert len(everything) == int(np.sum(table.regions == 1))
    empty = RegionTable(SPEEDS, FUELS, np.ones((11, 9), dtype=int))
    assert representative_points(empty, 4, 2) == []
    with pytest.raises(InputError):
        representative_points(table, 7)


def test_frame_round_trip_and_config(table):
    S, F = np.meshgrid(SPEEDS, FUELS, indexing="ij")
    df = pd.DataFrame({"speed_rpm": S.ravel(), "fuel_mm3": F.ravel(),
                       "x_egr": x_egr_field().ravel()}).sample(frac=1.0, random_state=0)
    t2 = RegionTable.from_frame(df, TH)
    assert np.array_equal(t2.regions, table.regions)
    out = table.to_frame()
    assert len(out) == 99 and set(out["region_label"]) == set(REGION_LABELS.values())
    cfg = {"speed_threshold_rpm": 1700, "fuel_threshold_mm3": 90, "x_egr_threshold": 0.2}
    assert RegionThresholds.from_config(cfg) == TH
    with pytest.raises(InputError):
        RegionThresholds.from_config({"speed_threshold_rpm": 1700})
    with pytest.raises(InputError):
        RegionTable.from_frame(df.iloc[1:], TH)
