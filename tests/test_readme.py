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
