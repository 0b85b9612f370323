"""Figures that read at a glance: nothing a figure draws is cut at its edge.

Text that runs past a figure's box is cut there, so its glyphs touch the image's edge. Every
committed figure (as git has it) must keep a background border, except the MuJoCo renders,
which fill their frame. And ``plots._common._save`` must keep one for a figure whose title is
far too long, so that a new figure cannot be cut either."""

import io
import os
import subprocess

import numpy as np
import pytest
from PIL import Image

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the MuJoCo renders (``render.still``): a scene that fills the image
RENDERS = {"task2_frame.png", "task1_trace_frame.png"}
BORDER_PX = 2


def _touching(path) -> float:
    """The share of the outer ``BORDER_PX`` pixels that differ from the corner's colour and
    opacity (``path``: a file, or a PNG's bytes; any PNG mode, read as 8-bit RGBA)."""
    with Image.open(io.BytesIO(path) if isinstance(path, bytes) else path) as im:
        px = np.asarray(im.convert("RGBA"), dtype=np.int16)
    bg, b = px[0, 0], BORDER_PX
    edge = np.concatenate([px[:b].reshape(-1, 4), px[-b:].reshape(-1, 4),
                           px[:, :b].reshape(-1, 4), px[:, -b:].reshape(-1, 4)])
    return float((np.abs(edge - bg).max(axis=1) > 25).mean())


def _committed():
    out = subprocess.run(["git", "ls-files", "figures"], capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        pytest.skip("not a git checkout: no committed figures to read")
    return [f for f in out.stdout.split() if f.endswith(".png") and os.path.basename(f) not in RENDERS]


def _indexed(path) -> bytes:
    return subprocess.run(["git", "show", f":{path}"], capture_output=True, cwd=ROOT, check=True).stdout


def test_no_committed_figure_is_cut_at_its_edge():
    files = _committed()
    assert len(files) >= 30
    # as git has them (its index), not as a user's run of the first command left them
    cut = {f: share for f in files if (share := _touching(_indexed(f))) > 0}
    assert not cut, f"drawn up to the image's edge (share of the border): {cut}"


def test_a_title_far_too_long_is_kept_whole(tmp_path):
    from aerobull_jax.plots._common import _save, plt

    fig, ax = plt.subplots(figsize=(3.0, 2.0))
    ax.plot([0, 1], [0, 1])
    ax.set_title("identify: " + ", ".join(f"parameter_{i} {0.1 * i:.4g}" for i in range(12)))
    ax.set_ylabel("a label long enough to run past the top and the bottom of this small figure")
    path = _save(fig, str(tmp_path / "long.png"))
    assert _touching(path) == 0
    # the same figure written as it was before _save cut the image to what it draws: cut at both ends
    fig, ax = plt.subplots(figsize=(3.0, 2.0))
    ax.set_title("identify: " + ", ".join(f"parameter_{i} {0.1 * i:.4g}" for i in range(12)))
    fig.savefig(tmp_path / "plain.png", dpi=130)
    plt.close(fig)
    assert _touching(tmp_path / "plain.png") > 0
    # in greyscale, and a glyph cut on a transparent background, the same
    with Image.open(tmp_path / "plain.png") as im:
        im.convert("L").save(tmp_path / "grey.png")
        rgba = np.asarray(im.convert("RGBA")).copy()
    rgba[..., 3] = np.where(rgba[..., :3].min(axis=2) > 250, 0, 255)  # white made transparent
    rgba[..., :3] = 0
    Image.fromarray(rgba).save(tmp_path / "clear.png")
    assert _touching(tmp_path / "grey.png") > 0 and _touching(tmp_path / "clear.png") > 0
