"""numpydoc with its docstring template compiled once per build, not once per docstring.

numpydoc renders every docstring through the Jinja template
``numpydoc_docstring.rst``, and its ``get_doc_object`` builds a new template
environment and compiles that template again for each of the build's
thousands of docstrings: about a fifth of the site's build time, for the
same template every time.  numpydoc's ``setup`` takes the function it calls
as an argument, so this extension hands it one that compiles the template on
the first docstring of a builder and reuses it; the rendered pages do not
change.
"""

from __future__ import annotations

import os

import numpydoc
from jinja2 import FileSystemLoader
from jinja2.sandbox import SandboxedEnvironment
from numpydoc import docscrape, docscrape_sphinx
from numpydoc import numpydoc as numpydoc_extension
from sphinx.jinja2glue import BuiltinTemplateLoader

#: numpydoc's own template folder.
TEMPLATES = os.path.join(os.path.dirname(numpydoc.__file__), "templates")
TEMPLATE = "numpydoc_docstring.rst"


class _Templates:
    """The compiled docstring template per builder (None: outside a Sphinx build)."""

    def __init__(self) -> None:
        self.by_builder: dict[int, object] = {}

    def get(self, builder):
        key = id(builder)
        if key not in self.by_builder:
            if builder is not None:
                loader = BuiltinTemplateLoader()
                loader.init(builder, dirs=[TEMPLATES])
            else:
                loader = FileSystemLoader([TEMPLATES])
            self.by_builder[key] = SandboxedEnvironment(loader=loader).get_template(TEMPLATE)
        return self.by_builder[key]


def _doc_object_with(templates: _Templates):
    def get_doc_object(obj, what=None, doc=None, config=None, builder=None):
        """numpydoc's ``docscrape_sphinx.get_doc_object``, with the template from ``templates``."""
        config = {**(config or {}), "template": templates.get(builder)}
        return docscrape.get_doc_object(
            obj,
            what=what,
            doc=doc,
            config=config,
            class_doc=docscrape_sphinx.SphinxClassDoc,
            func_doc=docscrape_sphinx.SphinxFunctionDoc,
            obj_doc=docscrape_sphinx.SphinxObjDoc,
        )

    return get_doc_object


def setup(app):
    numpydoc_extension.get_doc_object = _doc_object_with(_Templates())
    return {"parallel_read_safe": True, "parallel_write_safe": True}
