# Configuration file for the Sphinx documentation builder, laid out as Stable-Baselines3's docs/conf.py.
# Build: `make docs` (sphinx-build -W: warnings are errors), output in docs/_build/html.
import datetime
import importlib.util
import os
import re
import sys

# Try to enable copy button
try:
    import sphinx_copybutton  # noqa: F401

    enable_copy_button = True
except ImportError:
    enable_copy_button = False

# The package (autodoc) and the local extension (the parameter tables of the algorithm pages)
sys.path.insert(0, os.path.abspath(".."))
sys.path.insert(0, os.path.abspath("_ext"))

from sb3_bdqn.version import __version__

# -- Project information -----------------------------------------------------

project = "sb3-bdqn"
copyright = f"2026-{datetime.date.today().year}, sb3-bdqn developers"
author = "sb3-bdqn developers"
version = __version__
release = __version__

# -- General configuration ---------------------------------------------------

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
    "param_table",
]
if enable_copy_button:
    extensions.append("sphinx_copybutton")

autodoc_typehints = "description"
autodoc_member_order = "bysource"
# Optional extras (rl_zoo3, MinAtar, ale_py, ray) are imported lazily by the package; mock what a docs-only
# install lacks, so that the API pages build from `pip install -e ".[docs]"` too.
autodoc_mock_imports = [
    name for name in ("rl_zoo3", "minatar", "ale_py", "ray", "optuna") if not importlib.util.find_spec(name)
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
master_doc = "index"
language = "en"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "README.md"]
pygments_style = "sphinx"

# -- Options for HTML output -------------------------------------------------

html_theme = "sphinx_rtd_theme"
html_static_path = ["_static"]
html_css_files = ["css/tables.css"]
html_title = f"sb3-bdqn {__version__}"
htmlhelp_basename = "sb3bdqndoc"

# -- Extension configuration -------------------------------------------------

myst_heading_anchors = 4
myst_enable_extensions = [
    "attrs_inline",
    "colon_fence",
    "deflist",
    "dollarmath",
    "fieldlist",
    "html_image",
    "substitution",
]


# -- Docstrings ----------------------------------------------------------------
# The package's docstrings write set sizes as |A| (plain text, read in the source too); in reStructuredText that
# is a substitution reference. Escape such pipes outside inline literals before autodoc parses the docstring.
_PIPES = re.compile(r"(?<![\\|`])\|([^|`\s][^|`]*?)\|(?![|_`])")


def _escape_set_sizes(app, what, name, obj, options, lines):
    for index, line in enumerate(lines):
        parts = line.split("``")
        for part in range(0, len(parts), 2):  # even parts are outside ``literals``
            parts[part] = _PIPES.sub(r"\\|\1\\|", parts[part])
        lines[index] = "``".join(parts)


def setup(app):
    app.connect("autodoc-process-docstring", _escape_set_sizes)
