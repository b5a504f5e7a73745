"""A labelled equation shows its label, not a running number.

The theory pages cite the seed paper's own equation numbers, (1) to (29), in
their text, and the docstrings cite a page's displayed equations by their
MyST label, e.g. ``docs/theory/seed-model.md, eq. (eq-nutation-frequency)``.
The running number Sphinx would print beside a labelled equation ((5) beside
the sign trap, whose paper number is none) contradicts the first and hides
the second, so every labelled displayed equation shows its label instead.
The pages refer to equations in words, not with the ``eq`` role (which would
still print the running number).
"""

from __future__ import annotations

from docutils import nodes


def _show_labels(app, doctree) -> None:
    for node in doctree.findall(nodes.math_block):
        if node.get("label") and node.get("number"):
            node["number"] = node["label"]


def setup(app):
    app.connect("doctree-read", _show_labels)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
