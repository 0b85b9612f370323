"""The README holds no stale number, and its Python API example runs.

The blocks are checked against the outputs as git has them (``readme.SOURCE = "git"``):
a user's own ``aerobull reproduce`` rewrites ``figures/`` with their CPU's timings and
round-off, and must not make this suite fail."""

import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "experiments"))

import readme  # noqa: E402

readme.SOURCE = "git"


def _text():
    with open(os.path.join(ROOT, "README.md")) as f:
        return f.read()


def test_every_measured_block_is_rendered_from_the_committed_outputs():
    text = _text()
    names = [m.group(2) for m in readme.BLOCK.finditer(text)]
    assert set(names) == set(readme.BLOCKS), set(readme.BLOCKS) ^ set(names)
    # each once: a section pasted twice keeps its blocks fresh and its prose stale (it happened)
    assert len(names) == len(set(names)), sorted(n for n in set(names) if names.count(n) > 1)
    for m in readme.BLOCK.finditer(text):
        want = readme.BLOCKS[m.group(2)]().rstrip() + "\n"
        assert m.group(3) == want, f"README block {m.group(2)!r} is stale: run python experiments/readme.py"


def test_no_section_heading_twice():
    heads = re.findall(r"^#{2,4} .+$", _text(), re.M)
    assert len(heads) == len(set(heads)), sorted(h for h in set(heads) if heads.count(h) > 1)


def test_the_reproduce_table_is_report_md():
    # the README's table is REPORT.md's, row for row
    report = readme._load("figures/REPORT.md")
    rows = [line for line in report.splitlines() if line.startswith("| ") and "kind" not in line]
    assert len(rows) >= 15
    for row in rows:
        assert row in _text(), row


def test_quick_start_has_exactly_two_commands():
    text = _text()
    start = text.index("## Quick start")
    section = text[start:text.index("\n## ", start + 10)]
    blocks = re.findall(r"```bash\n(.*?)```", section, re.S)
    assert [b.strip() for b in blocks] == ["pip install . && aerobull reproduce", "pip install '.[test]' && pytest"]


def test_the_python_api_example_runs(tmp_path):
    text = _text()
    code = re.search(r"<!-- api-example -->\n```python\n(.*?)```", text, re.S).group(1)
    # the same calls, two samples of 13 s: the program of tests/test_resume.py (their xdist group)
    code = code.replace("samples=4)", "samples=2, duration=13.0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert r.returncode == 0, r.stderr[-1500:]
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3 and lines[0].startswith("mu = ") and "tip slide" in lines[0]
