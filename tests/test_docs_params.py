"""The parameter tables of the algorithm pages list every constructor parameter with the default the code has."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = {"sb3_bdqn.BDQN": ROOT / "docs" / "modules" / "bdqn.md", "sb3_bdqn.SU": ROOT / "docs" / "modules" / "su.md"}


def load_extension():
    spec = importlib.util.spec_from_file_location("param_table", ROOT / "docs" / "_ext" / "param_table.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def directive(page: Path, target: str) -> tuple[set[str], list[str]]:
    """The ``:sb3:`` names and the content lines of the page's ``param-table`` directive for ``target``."""
    lines = page.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == f".. param-table:: {target}")
    sb3: set[str] = set()
    content: list[str] = []
    for line in lines[start + 1 :]:
        if line.strip() == "```":
            break
        option = re.match(r"\s*:sb3:(.*)", line)
        if option:
            sb3 = set(option.group(1).split())
        elif line.strip():
            content.append(line.strip())
    return sb3, content


@pytest.mark.parametrize("target", sorted(PAGES))
def test_parameter_table_matches_constructor(target):
    extension = load_extension()
    sb3, content = directive(PAGES[target], target)
    rows, problems = extension.table_rows(target, extension.parse_content(content), sb3)
    assert not problems, f"{PAGES[target].relative_to(ROOT)}: " + "; ".join(problems)
    assert {name for name, _, source in rows if source != extension.SB3_SOURCE}, "every row would be SB3's"


def test_parameter_table_reports_drift():
    extension = load_extension()
    rows, problems = extension.table_rows(
        "sb3_bdqn.BDQN", {"learning_rate": ("0.1", "paper"), "no_such_parameter": ("1", "x")}, {"policy", "env"}
    )
    assert "learning_rate documented with default 0.1, the code has 0.0025" in problems
    assert "'no_such_parameter' is not a parameter of the constructor" in problems
    assert "parameter 'gamma' has no source in the table" in problems
    assert rows[0] == ("policy", "(required)", extension.SB3_SOURCE)
    assert extension.format_default(1_000_000) == "1_000_000" and extension.format_default((1, "episode")) == "(1, 'episode')"
