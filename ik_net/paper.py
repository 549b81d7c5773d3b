"""The paper's numbers (SPEC.md): its 7 test points, its ANN's answers and what they reach.

One copy for the whole project: evaluation, the dry run's "closer than the paper" column and
the tests all read these.
"""

from __future__ import annotations

import numpy as np

# Table 1 / Table 2: desired points (cm), the paper's ANN joints (deg), the points reached (cm).
PAPER_DESIRED_CM = np.array(
    [
        [16.39, 1.722, 21.1],
        [21.0, 5.0, 15.0],
        [18.54, 8.25, 12.28],
        [24.0, 16.5, 7.3],
        [12.0, 9.0, 21.0],
        [8.0, 4.0, 25.0],
        [14.0, 11.0, 16.0],
    ]
)
PAPER_JOINTS_DEG = np.array(
    [
        [5.847, 22.54, 15.157, 54.94],
        [13.439, 4.959, 13.167, 59.95],
        [23.68, 2.085, 3.724, 82.43],
        [34.82, 0.656, 3.922, 28.86],
        [36.81, 22.69, 15.31, 61.84],
        [26.69, 39.88, 15.32, 57.07],
        [38.24, 6.928, 13.94, 76.61],
    ]
)
PAPER_OBTAINED_CM = np.array(
    [
        [16.42, 1.68, 21.16],
        [21.10, 5.04, 14.96],
        [18.57, 8.14, 12.44],
        [23.92, 16.64, 7.04],
        [12.08, 9.04, 21.08],
        [8.05, 4.05, 24.98],
        [13.97, 11.00, 15.91],
    ]
)


def paper_targets_m() -> np.ndarray:
    return PAPER_DESIRED_CM * 1e-2


def paper_errors_mm() -> np.ndarray:
    """The paper's own per-point error: Table 2 desired vs obtained (1.41 mm mean, 3.03 max)."""
    return np.linalg.norm(PAPER_OBTAINED_CM - PAPER_DESIRED_CM, axis=1) * 10.0
