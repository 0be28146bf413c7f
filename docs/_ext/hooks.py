"""MkDocs hook: stable anchors for the numbered sections of docs/method.md.

On the site, "## 5. Metrics" gets the id ``s5`` and "### 5.2 K-L divergence" the id ``s5.2``,
whatever the title says, so citations ("docs/method.md §5.2") link to ``method.html#s5.2``;
the page's own "§n" references become links too. The Markdown file itself stays plain.
"""

from __future__ import annotations

import re

METHOD_PAGE = "method.md"
HEADING = re.compile(r"^#{2,6}\s+(\d+(?:\.\d+)*)\.?\s")
SECTION = re.compile(r"(?<![\[\w])§(\d+(?:\.\d+)*)")


def anchor(number: str) -> str:
    """The site's id of section ``number`` of docs/method.md."""
    return f"s{number}"


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    if page.file.src_uri != METHOD_PAGE:
        return markdown
    lines, fenced = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        m = None if fenced else HEADING.match(line)
        if m:
            line = f"{line.rstrip()} {{#{anchor(m.group(1))}}}"
        elif not fenced:
            line = SECTION.sub(lambda s: f"[§{s.group(1)}](#{anchor(s.group(1))})", line)
        lines.append(line)
    return "\n".join(lines) + "\n"
