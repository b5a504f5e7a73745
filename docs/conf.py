"""Sphinx configuration of the spinaxis documentation.

``make docs`` builds the whole site with the notebooks executed.  Two
switches, given as ``-D name=value`` to ``sphinx-build``, keep a build
quick (``tests/test_docs.py`` uses them):

* ``nb_execution_mode=off`` renders the notebooks without running them;
* ``spinaxis_notebook_figures=0`` drops the check that every executed
  notebook page shows a figure (it is on when the notebooks run).
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

import spinaxis  # noqa: E402  (the extensions folder goes on the path first)

project = "spinaxis"
author = "the spinaxis authors"
copyright = "the spinaxis authors"
release = spinaxis.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "spinaxis_numpydoc",
    "myst_nb",
    "sphinxcontrib.bibtex",
    "sphinx_copybutton",
    "spinaxis_api",
    "spinaxis_scenario",
    "spinaxis_notebooks",
    "spinaxis_cli",
    "spinaxis_equations",
]

root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints", "api/modules.rst.inc"]
templates_path = ["_templates"]
html_static_path = ["_static"]
html_css_files = ["spinaxis.css"]
html_theme = "pydata_sphinx_theme"
html_title = f"spinaxis {release}"
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"changelog": [], "benchmarks": []}

# Markdown pages (MyST) and notebooks (myst-nb).
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force"
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# API pages: spinaxis_api writes one page per module; numpydoc renders the
# docstrings; a type named in a docstring stays text (no cross-reference
# guessing), the roles written in the docstrings are checked.
autosummary_generate = False
autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

bibtex_bibfiles = ["references.bib"]
bibtex_default_style = "unsrt"
bibtex_reference_style = "author_year"

copybutton_prompt_text = r"\$ |>>> |\.\.\. "
copybutton_prompt_is_regexp = True

# linkcheck runs offline: every external address is left alone, so only the
# internal links (pages, anchors, downloads) are checked.
linkcheck_ignore = [r"https?://.*"]
linkcheck_anchors = False

suppress_warnings = ["mystnb.unknown_mime_type"]
