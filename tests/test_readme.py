"""The README's Python example runs as written and prints what the README says it prints."""

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _block(text: str, lang: str, after: str) -> str:
    start = text.index(after)
    m = re.compile(rf"```{lang}\n(.*?)```", re.S).search(text, start)
    assert m, f"no ```{lang} block after {after!r}"
    return m.group(1)


def test_the_python_example_runs_and_prints_what_is_shown():
    text = README.read_text()
    code = _block(text, "python", "## From Python")
    shown = _block(text, "text", "It prints").strip().splitlines()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    assert out.getvalue().strip().splitlines() == shown


def _tour_lines(text: str) -> list[str]:
    """The tour's command lines, in order, without the comments and the ``heavy`` ones."""
    block = _block(text, "sh", "## A short tour of the command line")
    out = []
    for line in block.splitlines():
        code, _, comment = line.partition("  #")
        code = code.strip()
        if not code or code.startswith("#") or comment.strip().startswith("heavy"):
            continue
        out.append(code)
    return out


def test_the_tour_runs_as_written_in_a_fresh_folder(tmp_path):
    """Every light line of the README's tour exits 0, in order, from a folder holding only what
    a clone has (``docs/examples``)."""
    import os
    import shutil
    import subprocess
    import sys

    lines = _tour_lines(README.read_text())
    assert len(lines) >= 20 and any(line.startswith("pfsm simulate") for line in lines)
    shutil.copytree(README.parent / "docs" / "examples", tmp_path / "docs" / "examples")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for line in lines:
        done = subprocess.run(line, shell=True, cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, f"{line}: {done.stderr[-800:]}"
