"""
``param-table``: the constructor parameters of an algorithm as a table (name, default, source), checked against the code.

Used inside an ``{eval-rst}`` block of an algorithm page::

    .. param-table:: sb3_bdqn.BDQN
       :sb3: policy env tau replay_buffer_class ...

       learning_rate: 0.0025 | paper, Sec. VI-b (RMSProp)
       learning_starts: 100 | SB3's DQN; the paper's 50,000 is in the ``atari`` preset

Each content line is ``name: documented default | source``. The default column shows the value read from the
signature; the build warns (an error under ``sphinx-build -W``) when a documented default differs from it, when a
parameter of the signature is neither listed nor named in ``:sb3:`` (parameters with SB3's ``DQN`` meaning and
default), and when a listed name is not a parameter. So the table cannot drift from the code.
"""

import importlib
import inspect
from collections.abc import Iterable
from typing import Any, ClassVar

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)

#: What the source column says for the parameters named in ``:sb3:``
SB3_SOURCE = "as SB3's ``DQN``"
#: Constructor parameters that are SB3 plumbing, never shown
HIDDEN = ("self", "_init_setup_model")


def format_default(value: Any) -> str:
    """The default as the table shows it (``1_000_000`` for large integers, ``(1, 'episode')`` for tuples)."""
    if value is inspect.Parameter.empty:
        return "(required)"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10_000:
        return f"{value:_}"
    return repr(value)


def normalise(text: str) -> str:
    """Compare defaults without digit separators, spaces or quote style."""
    return text.replace("_", "").replace(" ", "").replace('"', "'")


def resolve(path: str) -> Any:
    """The object at a dotted path, e.g. ``sb3_bdqn.BDQN``."""
    module_name, _, attribute = path.rpartition(".")
    return getattr(importlib.import_module(module_name), attribute)


def parse_content(lines: Iterable[str]) -> dict[str, tuple[str, str]]:
    """``{name: (documented default, source)}`` from the directive's ``name: default | source`` lines."""
    documented: dict[str, tuple[str, str]] = {}
    for line in lines:
        if not line.strip():
            continue
        name, _, rest = line.partition(":")
        default, _, source = rest.partition("|")
        documented[name.strip()] = (default.strip(), source.strip())
    return documented


def table_rows(
    target: str, documented: dict[str, tuple[str, str]], sb3: set[str]
) -> tuple[list[tuple[str, str, str]], list[str]]:
    """
    The table's rows ``(name, default read from the signature, source)`` and the problems found.

    :param target: Dotted path of the class whose constructor is documented
    :param documented: Output of :func:`parse_content`
    :param sb3: Parameters whose meaning and default are SB3 DQN's
    :return: ``(rows, problems)``; each problem is a sentence naming the parameter
    """
    signature = inspect.signature(resolve(target).__init__)
    parameters = {name: p for name, p in signature.parameters.items() if name not in HIDDEN}
    problems = [
        f"{name!r} is not a parameter of the constructor" for name in [*documented, *sorted(sb3)] if name not in parameters
    ]
    rows = []
    for name, parameter in parameters.items():
        live = format_default(parameter.default)
        if name in documented:
            default, source = documented[name]
            if normalise(default) != normalise(live):
                problems.append(f"{name} documented with default {default}, the code has {live}")
        elif name in sb3:
            source = SB3_SOURCE
        else:
            problems.append(f"parameter {name!r} has no source in the table")
            source = ""
        rows.append((name, live, source))
    return rows, problems


class ParamTable(SphinxDirective):
    required_arguments = 1
    has_content = True
    option_spec: ClassVar[dict[str, Any]] = {"sb3": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        target = self.arguments[0]
        rows, problems = table_rows(target, parse_content(self.content), set(self.options.get("sb3", "").split()))
        location = self.get_location()
        for problem in problems:
            logger.warning("param-table %s: %s", target, problem, location=location)
        lines = [".. list-table::", "   :header-rows: 1", "   :widths: 22 14 64", ""]
        lines += ["   * - parameter", "     - default", "     - source"]
        for name, live, source in rows:
            lines += [f"   * - ``{name}``", f"     - ``{live}``", f"     - {source}"]
        container = nodes.container(classes=["param-table"])
        self.state.nested_parse(StringList(lines, source=location or ""), self.content_offset, container)
        return [container]


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("param-table", ParamTable)
    return {"version": "1.0", "parallel_read_safe": True, "parallel_write_safe": True}
