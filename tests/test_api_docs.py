"""Every Python example of docs/api.md runs as written, each in a fresh process and a fresh
temporary working directory (so they run from any folder and cannot rot)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parent.parent / "docs" / "api.md"


def _examples() -> list[tuple[str, str]]:
    """(section title, code) of every ```python block of the page."""
    out, section = [], ""
    for m in re.finditer(r"^## ([^\n]+)$|^```python\n(.*?)^```$", PAGE.read_text(), re.M | re.S):
        if m.group(1):
            section = m.group(1)
        else:
            out.append((section, m.group(2)))
    return out


EXAMPLES = _examples()


def test_the_page_has_an_example_per_section():
    sections = re.findall(r"^## (.+)$", PAGE.read_text(), re.M)
    assert sections and {s for s, _ in EXAMPLES} == set(sections)


@pytest.mark.render
@pytest.mark.parametrize("section,code", EXAMPLES, ids=[s for s, _ in EXAMPLES])
def test_example_runs(section, code, tmp_path):
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"docs/api.md, {section}:\n{r.stderr[-3000:]}"
    assert r.stdout.strip(), "an example prints what it shows"
