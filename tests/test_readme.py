"""The README's Python example runs and prints what the README says it prints; the README
stays a short front page whose links reach the guide's pages."""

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


MAX_README_LINES = 300
"""The README is the front page: what it is, the set-up, one example, a map into the guide
(issue 26). The details live in docs/guide/, whose examples tests/test_guide.py runs."""


def test_readme_is_short_and_links_into_the_guide() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= MAX_README_LINES
    linked = set(re.findall(r"\(docs/guide/(\w+)\.rst\)", text))
    pages = {p.stem for p in (README.parent / "docs" / "guide").glob("*.rst")}
    # every guide page is reached from the README, and every link has its page
    assert (sorted(pages - linked), sorted(linked - pages)) == ([], [])
