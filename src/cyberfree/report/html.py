"""Self-contained HTML report (figures embedded) and its Markdown twin."""

from __future__ import annotations

import base64
import html
from typing import TYPE_CHECKING

from ..io import write_text
from ..scenario import Scenario

if TYPE_CHECKING:
    from ..reproduce import Reproduction

_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;
text-align:right}th{background:#eee}figure{display:inline-block;margin:.5em}
img{max-width:340px}figcaption{font-size:.8em;text-align:center}"""


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def table_rows(rows: list[dict], columns: list[str]) -> tuple[str, str]:
    """An HTML table and a Markdown table of the same rows."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in columns)
                   + "</tr>" for r in rows)
    md = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    md += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return f"<table><tr>{head}</tr>{body}</table>", "\n".join(md)


def _img(path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'


def write_report(rep: Reproduction, scn: Scenario) -> None:
    """Write ``report.html`` and ``report.md`` for a reproduction into ``rep.out``."""
    m = rep.metrics
    rows = [{"design": k, **v} for k, v in m.get("controllers", {}).items()]
    cols = ["design", "n", "mean_cost", "mean_final_distance", "kl_nats", "entropy_nats"]
    t_html, t_md = table_rows(rows, cols)
    figs = "".join(
        f"<figure>{_img(p)}<figcaption>{html.escape(name)}</figcaption></figure>"
        for name, paths in rep.figures.items() for p in paths if p.suffix == ".png")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>cyberfree reproduction"
            f"</title><style>{_CSS}</style></head><body><h1>cyberfree: reproduction of "
            f"Pervan &amp; Murphey (2020)</h1><p>Scenario <code>{html.escape(scn.name)}"
            f"</code> ({scn.fingerprint}).</p><h2>Ideal and null controllers</h2>{t_html}"
            f"<h2>Figures</h2>{figs}</body></html>")
    write_text(rep.out / "report.html", page)
    md_figs = "\n".join(f"![{name}](figures/{p.name})" for name, paths in rep.figures.items()
                        for p in paths if p.suffix == ".png")
    write_text(rep.out / "report.md",
               f"# cyberfree: reproduction of Pervan & Murphey (2020)\n\nScenario `{scn.name}`."
               f"\n\n## Ideal and null controllers\n\n{t_md}\n\n## Figures\n\n{md_figs}\n")
