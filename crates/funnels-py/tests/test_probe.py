"""contact_modes: the probe's fit dx = A dx_d, o_m = diag(A)."""

import numpy as np
import pytest

import funnels


def test_free_and_blocked_axes():
    dx_d = funnels.probe_perturbations(0.5)
    assert dx_d.shape == (6, 3)
    a = np.diag([1.0, 0.0, 0.5])
    modes = funnels.contact_modes(dx_d, dx_d @ a.T)
    np.testing.assert_allclose(modes, [1.0, 0.0, 0.5], atol=1e-12)
    fit = funnels.probe_fit(dx_d, dx_d @ a.T)
    np.testing.assert_allclose(fit["a"], a, atol=1e-12)
    assert fit["residual_cm"] < 1e-12


def test_a_wall_blocking_one_way():
    dx_d = funnels.probe_perturbations(0.5)
    dx = dx_d.copy()
    dx[0, 0] = 0.0  # +x blocked
    modes = funnels.contact_modes(dx_d, dx)
    assert 0.4 < modes[0] < 0.6 and abs(modes[1] - 1) < 1e-12


@pytest.mark.parametrize(
    "dx_d, dx, error",
    [
        (np.zeros((6, 3)), np.zeros((6, 3)), ValueError),  # rank deficient
        (np.eye(3)[:2], np.eye(3)[:2], ValueError),  # too few
        (np.eye(3), np.eye(4)[:, :3], ValueError),  # row counts differ
        (np.eye(3), np.full((3, 3), np.nan), ValueError),
        (np.ones((3, 2)), np.ones((3, 2)), ValueError),  # not 3 columns
        (np.array([]), np.array([]), ValueError),
        (np.eye(3).astype(complex), np.eye(3), TypeError),
        ([["a", "b", "c"]] * 3, np.eye(3), TypeError),
    ],
)
def test_bad_samples_raise(dx_d, dx, error):
    with pytest.raises(error):
        funnels.contact_modes(dx_d, dx)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="rank_tolerance"):
        funnels.contact_modes(np.eye(3), np.eye(3), rank_tolerance=2.0)
    with pytest.raises(ValueError, match="size_cm"):
        funnels.probe_perturbations(-1.0)
