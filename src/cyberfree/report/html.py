"""Self-contained HTML report (figures embedded) and its Markdown twin.

The page walks through the paper's sections with the numbers that were just measured: both
renderings are built from one list of blocks (heading, paragraph, table, figure), so the
HTML and the Markdown never say different things.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import TYPE_CHECKING

from ..io import write_text
from ..scenario import Scenario
from .comparison import design_summary, paper_comparison

if TYPE_CHECKING:
    from ..reproduce import Reproduction

__all__ = ["write_report", "report_blocks"]

_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
color:#222}table{border-collapse:collapse;margin:1em 0;font-size:.9em}td,th{border:1px solid
#bbb;padding:3px 8px;text-align:right}th{background:#eee}td:first-child{text-align:left}
figure{margin:1em 0}img{max-width:100%}figcaption{font-size:.85em;color:#555}
.differs{color:#a40}.reproduced{color:#070}"""


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return ", ".join(map(str, v))
    return str(v)


def _table(rows: list[dict], columns: list[str] | None = None) -> tuple:
    columns = columns or (list(rows[0]) if rows else [])
    return ("table", columns, [[_fmt(r.get(c)) for c in columns] for r in rows])


def report_blocks(rep: Reproduction, scn: Scenario) -> list[tuple]:
    """The report as blocks: ("h", level, text), ("p", text), ("table", cols, rows),
    ("fig", name, caption)."""
    m = rep.metrics
    b: list[tuple] = [
        ("h", 1, "cyberfree: reproduction of Pervan & Murphey (2020)"),
        ("p", f"“Algorithmic Design for Embodied Intelligence in Synthetic Cells”, IEEE T-ASE "
              f"2020, recomputed on scenario '{scn.name}' (fingerprint {scn.fingerprint}). "
              "Every number and figure on this page comes from the run that wrote it "
              "(`cyberfree reproduce`); metrics.json holds them all."),
        ("h", 2, "Summary of all designs"),
        _table(design_summary(m)),
        ("h", 2, "Paper against measured"),
        _table(paper_comparison(m), ["claim", "paper", "measured", "verdict"]),
        ("h", 2, "Sec. III–IV: the cell and its ideal controllers"),
        ("p", f"Six chemical sources, workspace {scn.bounds.tolist()}, dt = {scn.dt}, "
              f"tf = {scn.dynamics.tf}, {scn.montecarlo.n_eval} seeded rollouts per design. "
              "The discrete MPC holds each mode for T = "
              f"{scn.mpc.horizon} s; the continuous MPC places a source anywhere on a "
              f"{scn.mpc.lattice_spacing}-spaced lattice."),
        _table([{"controller": k, **v} for k, v in m.get("controllers", {}).items()],
               ["controller", "n", "mean_cost", "mean_final_distance", "kl_nats",
                "entropy_nats"]),
    ]
    b += [("fig", f"trajectories_{k}", f"{k}: Monte-Carlo trajectories (final positions red)")
          for k in m.get("controllers", {})]
    af = m.get("actuation_first")
    if af:
        fin = af["iterations"][-1]
        ctrl = m.get("controllers", {})
        null_cost = _fmt(ctrl.get("zero", {}).get("mean_cost"))
        mpc_cost = _fmt(ctrl.get("mpc", {}).get("mean_cost"))
        b += [
            ("h", 2, "Sec. V: actuation first (Algorithm 1)"),
            ("p", f"From the null policy, {len(af['iterations']) - 1} accepted iterations; "
                  f"stopped because {af['stop_reason']}. The final policy costs "
                  f"{_fmt(fin.get('eval_cost', fin['mean_cost']))} on the evaluation starts "
                  f"(null policy {null_cost}, MPC {mpc_cost}) with "
                  f"{fin['nodes']} FSM nodes, h = {_fmt(fin['entropy_nats'])} nats and "
                  f"KL = {_fmt(fin['kl_nats'])} nats. J in the table is the line-search "
                  "objective (its own 200 starts); 'eval_cost' is over the evaluation starts."),
            _table(af["iterations"], ["k", "gamma", "mean_cost", "eval_cost", "entropy_nats",
                                      "nodes", "kl_nats", "mean_final_distance"]),
            ("fig", "fig3_line_search", "Fig. 3: σ − γ·d along a line for three step sizes"),
            ("fig", "fig4_chattering", f"Fig. 4: the chattering policy, h = "
                                       f"{_fmt(af['chattering']['entropy_nats'])} nats"),
            ("fig", "fig5_actuation_first", "Fig. 5: the iterates of Algorithm 1"),
        ]
    timing = m.get("timing", {})
    if timing:
        b += [("h", 2, "Timing"), _table([{"stage": k, "seconds": v} for k, v in timing.items()])]
    return b


def _img_tag(paths: list[Path], name: str) -> str:
    png = next((p for p in paths if p.suffix == ".png"), None)
    if png is None:
        return ""
    data = base64.b64encode(png.read_bytes()).decode()
    return f'<img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'


def _render_html(blocks: list[tuple], figures: dict[str, list[Path]]) -> str:
    out = ["<!doctype html><html><head><meta charset='utf-8'><title>cyberfree reproduction"
           f"</title><style>{_CSS}</style></head><body>"]
    for blk in blocks:
        kind = blk[0]
        if kind == "h":
            out.append(f"<h{blk[1]}>{html.escape(blk[2])}</h{blk[1]}>")
        elif kind == "p":
            out.append(f"<p>{html.escape(blk[1])}</p>")
        elif kind == "table" and blk[2]:
            head = "".join(f"<th>{html.escape(c)}</th>" for c in blk[1])
            body = []
            for row in blk[2]:
                cells = []
                for c in row:
                    cls = (" class='reproduced'" if c == "reproduced" else
                           " class='differs'" if c.startswith("differs") else "")
                    cells.append(f"<td{cls}>{html.escape(c)}</td>")
                body.append("<tr>" + "".join(cells) + "</tr>")
            out.append(f"<table><tr>{head}</tr>{''.join(body)}</table>")
        elif kind == "fig" and blk[1] in figures:
            out.append(f"<figure>{_img_tag(figures[blk[1]], blk[1])}"
                       f"<figcaption>{html.escape(blk[2])}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out)


def _render_md(blocks: list[tuple], figures: dict[str, list[Path]]) -> str:
    out = []
    for blk in blocks:
        kind = blk[0]
        if kind == "h":
            out.append("#" * blk[1] + " " + blk[2])
        elif kind == "p":
            out.append(blk[1])
        elif kind == "table" and blk[2]:
            out.append("| " + " | ".join(blk[1]) + " |")
            out.append("|" + "---|" * len(blk[1]))
            out += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |"
                    for row in blk[2]]
        elif kind == "fig" and blk[1] in figures:
            png = next((p for p in figures[blk[1]] if p.suffix == ".png"), None)
            if png is not None:
                out.append(f"![{blk[2]}](figures/{png.name})")
        out.append("")
    return "\n".join(out)


def write_report(rep: Reproduction, scn: Scenario) -> None:
    """Write ``report.html`` (self-contained) and ``report.md`` into ``rep.out``."""
    blocks = report_blocks(rep, scn)
    write_text(rep.out / "report.html", _render_html(blocks, rep.figures))
    write_text(rep.out / "report.md", _render_md(blocks, rep.figures))
