"""Sphinx configuration of the gripmpc docs (MyST Markdown pages, the API reference from the docstrings).

Build (warnings are errors, every cross-reference must resolve)::

    python -m sphinx -W --keep-going -n -b html docs docs/_build/html

At build time ``_ext/gripmpc_docs.py`` writes the API pages (``api/``), the scenario field reference
(``scenario-fields.md``) and the handover diagram's Graphviz source (``_generated/``) from the code itself,
so none of them can fall behind it. The diagram needs Graphviz's ``dot`` on the PATH.
"""

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the gripmpc of this checkout, installed or not
sys.path.insert(0, str(DOCS / "_ext"))

project = "gripmpc"
author = "gripmpc developers"
copyright = "gripmpc developers"  # noqa: A001 (Sphinx's name)

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "gripmpc_docs",
]

source_suffix = {".md": "markdown"}
# Literal blocks in docstrings are port tables and formulas, not Python; fenced blocks name their language.
highlight_language = "none"
root_doc = "index"
exclude_patterns = ["_build", "results/*.json", "README.md"]
# The benchmark result pages are included into the topic pages, and linked from results/index.md.

myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# The docstrings are Google style; their types are prose (shape, unit, frame), not cross-references.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = False
autodoc_typehints = "signature"
autodoc_member_order = "bysource"
# Every public function and class with a docstring, also those a module leaves out of ``__all__`` (the
# docstrings refer to them); names starting with ``_`` stay out.
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_class_signature = "separated"
autodoc_preserve_defaults = True  # dataclass defaults as written, not "<factory>"
python_use_unqualified_type_names = True

html_theme = "furo"
html_title = "gripmpc"
html_static_path = []

# Types of other packages, which this offline build has no inventory for. Narrow on purpose: one pattern per
# package the signatures name, so an unresolved reference to gripmpc itself still fails the build.
nitpick_ignore_regex = [
    (r"py:.*", r"(np|numpy|npt)\..*"),
    (r"py:.*", r"(pydrake|torch|scipy|osqp|daqp|control|matplotlib|ray|yaml|lcm)\..*"),
    (r"py:.*", r"drake\.lcmt_\w+(\.\w+)*"),  # Drake's LCM message types (the ``drake`` Python package)
    (r"py:.*", r"(pathlib|collections\.abc|typing|argparse|dataclasses|logging|enum|concurrent|io|os)\..*"),
]
nitpick_ignore_regex += [
    # Private names (a base class, an annotation) are not documented on purpose.
    (r"py:class", r"gripmpc(\.\w+)*\._\w+"),
]
nitpick_ignore = [
    ("py:class", "Path"),
    ("py:class", "Sequence"),
    ("py:class", "Mapping"),
    ("py:class", "Iterable"),
    ("py:class", "Iterator"),
    ("py:class", "Callable"),
]
