"""The Python examples in the docs run."""

import re

import pytest

from conftest import REPO

PAGES = ["docs/python.md", "docs/gymnasium.md"]


@pytest.mark.parametrize("page", PAGES)
def test_python_blocks_run(page):
    text = (REPO / page).read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, f"{page} has no Python examples"
    for code in blocks:
        exec(compile(code, page, "exec"), {"__name__": "__docs__"})
