"""The README's Python example runs and prints what the README says it prints."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

from printed import assert_prints

README = Path(__file__).parent.parent / "README.md"


def _blocks() -> tuple[str, str]:
    text = README.read_text()
    code = re.search(r"## Python example\s+```python\n(.*?)```", text, re.S)
    out = re.search(r"prints\s+```\n(.*?)```", text, re.S)
    assert code and out, "README must hold the example and its output"
    return code.group(1), out.group(1)


def test_readme_example_prints_what_it_claims() -> None:
    code, expected = _blocks()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README-example", "exec"), {})
    assert_prints(buf.getvalue(), expected)


def test_readme_gives_the_two_commands() -> None:
    text = README.read_text()
    assert "coopreach reproduce" in text
    ci = (README.parent / ".ci" / "run").read_text()
    test_cmd = re.search(r"The tests.*?```bash\n(.*?)\n```", text, re.S)
    assert test_cmd and test_cmd.group(1).strip() in ci, "CI must run the README's test command"


def test_readme_shows_the_whole_custom_term_file_and_its_output() -> None:
    """The "Adding a term" section shows examples/custom_coupling.py whole, and what it prints
    (the file's own run is tests/test_examples.py; this keeps the README from drifting)."""
    import subprocess
    import sys

    text = README.read_text()
    section = re.search(r"## Adding a term\n(.*?)\n## ", text, re.S)
    assert section, "README must have an 'Adding a term' section"
    code = re.search(r"```python\n(.*?)```", section.group(1), re.S)
    out = re.search(r"prints\s+```\n(.*?)```", section.group(1), re.S)
    example = README.parent / "examples" / "custom_coupling.py"
    assert code and code.group(1).strip() == example.read_text().strip()
    proc = subprocess.run([sys.executable, str(example)], capture_output=True, text=True,
                          timeout=120)
    assert out and proc.returncode == 0, proc.stderr
    assert_prints(proc.stdout, out.group(1))


def test_readme_carrying_example_prints_what_it_claims() -> None:
    """The "Carrying together" section's example (a 10 s closed-chain run, ~5 s)."""
    text = README.read_text()
    section = re.search(r"## Carrying together\n(.*?)\n## ", text, re.S)
    assert section, "README must have a 'Carrying together' section"
    code = re.search(r"```python\n(.*?)```", section.group(1), re.S)
    out = re.search(r"prints\s+```\n(.*?)```", section.group(1), re.S)
    assert code and out
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code.group(1), "README-carrying", "exec"), {})
    assert_prints(buf.getvalue(), out.group(1))
