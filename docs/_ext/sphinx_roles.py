"""Griffe extension for the API pages: the package's docstrings are written for a terminal
and for Sphinx-style readers; the site is Markdown.

- each Sphinx role (:class:`Plan`, :func:`~a.b.c`) becomes inline code of its target
  (with "~", of its last part);
- each citation "docs/method.md §5.2" (and any "§n" joined to it, as in "docs/method.md §8,
  §9") becomes a link to that section of the method page (its stable anchor, see hooks.py).
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc):`(~?)\.?([^`]+)`")
_NUM = r"\d+(?:\.\d+)*"
METHOD_RUN = re.compile(rf"docs/method\.md\s+§{_NUM}(?:\s*(?:,|and)\s*§{_NUM})*")
SECTION = re.compile(rf"§({_NUM})")


def _code(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def _links(run: re.Match) -> str:
    text = run.group(0).replace("docs/method.md ", "docs/method.md\u00a0")
    return SECTION.sub(lambda s: f"[§{s.group(1)}][s{s.group(1)}]", text)


class SphinxRoles(griffe.Extension):
    """Rewrite the roles and method citations of every docstring once it is loaded."""

    def on_object(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            text = ROLE.sub(_code, obj.docstring.value)
            obj.docstring.value = METHOD_RUN.sub(_links, text)
