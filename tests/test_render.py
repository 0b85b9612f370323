"""Offscreen rendering: an image when GL is there, and a clear skip when it is not."""

import os
import subprocess
import sys

import pytest

from aerobull_jax import model, render
from aerobull_jax.jobs import common


def test_still_image_is_rendered(tmp_path):
    # In a fresh process, as the CLI does: the backend is chosen before mujoco loads.
    path = tmp_path / "frame.png"
    code = ("import sys; from aerobull_jax import render; render.choose_backend(); "
            "from aerobull_jax import model; b = model.build(); "
            "render.still(b.mj_model, b.mj_model.qpos0, sys.argv[1], 120, 160)")
    r = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        if os.environ.get("CI"):
            pytest.fail(f"CI installs OSMesa, so rendering must work there: {r.stderr[-400:]}")
        pytest.skip("no offscreen GL on this machine")
    from PIL import Image
    import numpy as np

    img = np.asarray(Image.open(path))
    assert img.shape == (120, 160, 3)
    assert img.std() > 5.0  # a scene, not a blank frame


def test_without_gl_only_the_image_is_skipped(tmp_path, capsys, monkeypatch):
    def no_gl(*a, **k):
        raise render.RenderUnavailable("offscreen rendering is not available (test)")

    monkeypatch.setattr(render, "_renderer", no_gl)
    b = model.build()
    assert common.still(str(tmp_path / "frame.png"), b, b.mj_model.qpos0) is None
    assert common.video(str(tmp_path), "run.gif", b, {"qpos": [b.mj_model.qpos0] * 2, "t": [0.0, 1.0]}) is None
    err = capsys.readouterr().err
    assert "skipping frame.png" in err and "skipping run.gif" in err
    assert not any(tmp_path.iterdir())
