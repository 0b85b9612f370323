"""The sweep's table: its metric columns, how two tables are compared, and how one is written."""

from __future__ import annotations

import os

import numpy as np

from aerobull_jax.tasks.task1 import COLUMNS as METRICS  # noqa: E402 - Task 1's columns

FLAGS = ("flipped", "slipped", "contact_lost", "nonfinite")

def assert_same_results(a: dict, b: dict, rtol=2e-4, atol=2e-5):
    """Two sweep tables agree, to float tolerance, wherever the physics is not chaotic.

    Once a tip slips, the run is chaotic: a different batch shape rounds
    floats differently, and that can decide whether the vehicle then pitches
    past the flip threshold. So ``slipped`` must agree everywhere. The other
    flags must agree where nothing slipped, and the metrics where no flag
    is set.
    """
    np.testing.assert_array_equal(a["slipped"], b["slipped"], err_msg="slipped")
    calm = ~np.asarray(a["slipped"])
    for k in FLAGS:
        np.testing.assert_array_equal(np.asarray(a[k])[calm], np.asarray(b[k])[calm], err_msg=k)
    ok = ~np.any([a[k] for k in FLAGS], axis=0)
    for k in METRICS:
        if k not in FLAGS:
            # slides and travels are in mm: 1 um is float rounding of a path summed over ticks
            tol = 1e-3 if k.endswith("_mm") else atol
            np.testing.assert_allclose(np.asarray(a[k])[ok], np.asarray(b[k])[ok], rtol=rtol, atol=tol,
                                       equal_nan=True, err_msg=k)


def write_table(path_npz: str, path_csv: str, table: dict):
    """The table as .npz and .csv, each written to a temporary name and renamed: a reader never
    sees half a file."""
    tmp = f"{path_npz}.tmp"
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **table)
    os.replace(tmp, path_npz)
    names = list(table)
    tmp = f"{path_csv}.tmp"
    with open(tmp, "w") as f:
        f.write(",".join(names) + "\n")
        for i in range(len(table[names[0]])):
            f.write(",".join(_fmt(table[k][i]) for k in names) + "\n")
    os.replace(tmp, path_csv)


def _fmt(x):
    if isinstance(x, (bool, np.bool_)):
        return "1" if x else "0"
    return "" if not np.isfinite(x) else f"{float(x):.6g}"
