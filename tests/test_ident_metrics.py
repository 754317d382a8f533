"""point_errors and error_table (Table I of the study) against hand computations."""

import numpy as np
import pytest

from airpath.errors import InputError
from airpath.ident import TABLE_COLUMNS, error_table, point_errors

BRIEF_COLUMNS = [
    "cycle",
    "model",
    "mean_abs_err_p_im_bar",
    "mean_abs_err_x_egr",
    "std_abs_err_p_im_bar",
    "std_abs_err_x_egr",
    "change_mean_abs_err_p_im_pct",
    "change_mean_abs_err_x_egr_pct",
    "change_std_abs_err_p_im_pct",
    "change_std_abs_err_x_egr_pct",
]


def test_point_errors_match_hand_recursion():
    rng = np.random.default_rng(0)
    n, m = 300, 3
    A = np.array([[0.9, 0.03], [-0.1, 0.8]])
    B = rng.normal(size=(2, m)) * 0.01
    x_ss, u_ss = np.array([1.5, 0.2]), np.array([20.0, 60.0, 50.0])
    x = x_ss + rng.normal(size=(n, 2)) * [0.05, 0.01]
    u = u_ss + rng.normal(size=(n, m))
    one = np.empty((n, 2))
    free = np.empty((n, 2))
    free[0] = x[0]
    for k in range(n - 1):
        one[k + 1] = x_ss + A @ (x[k] - x_ss) + B @ (u[k] - u_ss)
        free[k + 1] = x_ss + A @ (free[k] - x_ss) + B @ (u[k] - u_ss)
    got = point_errors(A, B, x_ss, u_ss, x, u, prefix="train_")
    exp_one = np.abs(one[1:] - x[1:]).mean(axis=0)
    exp_free = np.abs(free[1:] - x[1:]).mean(axis=0)
    assert got["train_onestep_mae_p_im_bar"] == pytest.approx(exp_one[0], rel=1e-12)
    assert got["train_onestep_mae_x_egr"] == pytest.approx(exp_one[1], rel=1e-12)
    assert got["train_freerun_mae_p_im_bar"] == pytest.approx(exp_free[0], rel=1e-12)
    assert got["train_freerun_mae_x_egr"] == pytest.approx(exp_free[1], rel=1e-12)
    # 50 steps ahead in the MPC's rate form: x_{j+1} = x_j + A (x_j - x_{j-1}) + B (u_j - u_{j-1})
    err = []
    for k in range(1, n - 50):
        xp, xc = x[k - 1].copy(), x[k].copy()
        for j in range(50):
            xn = xc + A @ (xc - xp) + B @ (u[k + j] - u[k + j - 1])
            xp, xc = xc, xn
        err.append(np.abs(xc - x[k + 50]))
    exp_h50 = np.mean(err, axis=0)
    assert got["train_h50_mae_p_im_bar"] == pytest.approx(exp_h50[0], rel=1e-10)
    assert got["train_h50_mae_x_egr"] == pytest.approx(exp_h50[1], rel=1e-10)
    assert len(got) == 6


def test_point_errors_of_a_delayed_model_match_hand_recursion():
    from airpath.structure import ModelStructure

    rng = np.random.default_rng(3)
    n = 200
    st = ModelStructure("delayed", 2, (3, 1), (2, 1))
    A = np.array([[[0.8, 0.02], [-0.1, 0.6]], [[0.1, 0.0], [0.05, 0.1]]])
    B = rng.normal(size=(2, st.n_regressors)) * 0.01
    x_ss, u_ss = np.array([1.5, 0.2]), np.array([20.0, 60.0])
    x = x_ss + rng.normal(size=(n, 2)) * [0.05, 0.01]
    u = u_ss + rng.normal(size=(n, 2))
    du = u - u_ss
    h = st.history  # max(na, 3 + 2) = 5

    def step(d, k):  # x_{k+1} - x_ss from deviations d (list-like by index) and inputs
        return (A[0] @ d[k] + A[1] @ d[k - 1] + B[:, 0] * du[k - 3, 0] + B[:, 1] * du[k - 4, 0]
                + B[:, 2] * du[k - 1, 1])

    dx = x - x_ss
    free = dx.copy()
    one = dx.copy()
    for k in range(h - 1, n - 1):
        one[k + 1] = step(dx, k)
        free[k + 1] = step(free, k)
    got = point_errors(A, B, x_ss, u_ss, x, u, structure=st)
    assert h == 5
    np.testing.assert_allclose([got["onestep_mae_p_im_bar"], got["onestep_mae_x_egr"]],
                               np.abs(one[h:] - dx[h:]).mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose([got["freerun_mae_p_im_bar"], got["freerun_mae_x_egr"]],
                               np.abs(free[h:] - dx[h:]).mean(axis=0), rtol=1e-12)


def test_error_table_statistics_and_changes():
    rng = np.random.default_rng(1)
    n = 500
    plant = np.column_stack([1.5 + 0.3 * rng.random(n), 0.2 + 0.05 * rng.random(n)])
    e_a = np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.02, n)])
    e_b = e_a * [0.5, 1.2]  # B: half the p_im error, 20 % more x_egr error
    e_c = np.column_stack([rng.normal(0, 0.07, n), rng.normal(0, 0.03, n)])
    preds = {"B": plant + e_b, "A": plant + e_a, "C": plant + e_c}
    tab = error_table("ftp", plant, preds)
    assert list(tab.columns) == BRIEF_COLUMNS == TABLE_COLUMNS
    assert list(tab["model"]) == ["A", "B", "C"] and set(tab["cycle"]) == {"ftp"}
    for name, err in (("A", e_a), ("B", e_b), ("C", e_c)):
        row = tab.set_index("model").loc[name]
        ae = np.abs(err)
        assert row["mean_abs_err_p_im_bar"] == pytest.approx(ae[:, 0].mean(), rel=1e-10)
        assert row["mean_abs_err_x_egr"] == pytest.approx(ae[:, 1].mean(), rel=1e-10)
        # sample std, ddof = 1
        assert row["std_abs_err_p_im_bar"] == pytest.approx(
            np.sqrt(((ae[:, 0] - ae[:, 0].mean()) ** 2).sum() / (n - 1)), rel=1e-10
        )
        assert row["std_abs_err_x_egr"] == pytest.approx(ae[:, 1].std(ddof=1), rel=1e-10)
    a, b, c = (tab.set_index("model").loc[k] for k in "ABC")
    assert b["change_mean_abs_err_p_im_pct"] == pytest.approx(-50.0, abs=1e-9)
    assert b["change_mean_abs_err_x_egr_pct"] == pytest.approx(20.0, abs=1e-9)
    assert b["change_std_abs_err_p_im_pct"] == pytest.approx(-50.0, abs=1e-9)
    assert b["change_std_abs_err_x_egr_pct"] == pytest.approx(20.0, abs=1e-9)
    # C's errors are drawn independently with 0.7 and 1.5 times A's sigma; |N(0, s)| scales
    # with s, so its changes are near -30 % and +50 % (sampling spread: several points).
    assert c["change_mean_abs_err_p_im_pct"] == pytest.approx(-30.0, abs=10.0)
    assert c["change_mean_abs_err_x_egr_pct"] == pytest.approx(50.0, abs=15.0)
    assert c["change_std_abs_err_p_im_pct"] == pytest.approx(-30.0, abs=10.0)
    for col in BRIEF_COLUMNS[6:]:
        assert a[col] == 0.0


def test_error_table_small_exact_example_and_ddof():
    plant = np.zeros((4, 2))
    pred_a = np.array([[1.0, -0.1], [-2.0, 0.2], [3.0, -0.3], [-4.0, 0.4]])
    tab = error_table("step", plant, {"A": pred_a, "B": pred_a * 0.7})
    a = tab.iloc[0]
    assert a["mean_abs_err_p_im_bar"] == pytest.approx(2.5)
    assert a["std_abs_err_p_im_bar"] == pytest.approx(np.sqrt(5.0 / 3.0))
    assert a["mean_abs_err_x_egr"] == pytest.approx(0.25)
    assert tab.iloc[1]["change_mean_abs_err_p_im_pct"] == pytest.approx(-30.0)
    tab0 = error_table("step", plant, {"A": pred_a}, ddof=0)
    assert tab0.iloc[0]["std_abs_err_p_im_bar"] == pytest.approx(np.sqrt(1.25))


def test_error_table_reproduces_table_one_percentages():
    # Constant errors with the study's means give its reported change: B vs A p_im -30 %.
    plant = np.zeros((10, 2))
    preds = {
        "A": np.full((10, 2), [0.1248, 0.0256]),
        "B": np.full((10, 2), [0.0873, 0.0250]),
        "C": np.full((10, 2), [0.0884, 0.0241]),
    }
    tab = error_table("ftp", plant, preds).set_index("model")
    assert round(tab.loc["B", "change_mean_abs_err_p_im_pct"], 1) == -30.0
    assert round(tab.loc["B", "change_mean_abs_err_x_egr_pct"], 1) == -2.3
    assert round(tab.loc["C", "change_mean_abs_err_p_im_pct"], 1) == -29.2  # paper: 29.1
    assert round(tab.loc["C", "change_mean_abs_err_x_egr_pct"], 1) == -5.9  # paper: 5.8


@pytest.mark.parametrize(
    ("plant", "preds"),
    [
        (np.zeros((5, 2)), {"B": np.zeros((5, 2))}),  # no reference model
        (np.zeros((5, 2)), {"A": np.zeros((4, 2))}),  # length mismatch
        (np.zeros((5, 3)), {"A": np.zeros((5, 3))}),  # three states
        (np.zeros((5, 2)), {"A": np.full((5, 2), np.nan)}),
    ],
)
def test_error_table_rejects_bad_input(plant, preds):
    with pytest.raises(InputError):
        error_table("ftp", plant, preds)
