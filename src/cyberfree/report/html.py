"""Self-contained HTML report (figures embedded) and its Markdown twin.

The page walks through the paper's sections with the numbers that were just measured: both
renderings are built from one list of blocks (heading, paragraph, table, figure), so the
HTML and the Markdown never say different things.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from ..io import write_text
from ..scenario import Scenario
from .comparison import design_summary, fabrication_summary, paper_comparison

__all__ = ["write_report", "report_blocks", "format_value"]

_CSS = """body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;
color:#222}table{border-collapse:collapse;margin:1em 0;font-size:.9em}td,th{border:1px solid
#bbb;padding:3px 8px;text-align:left;vertical-align:top}th{background:#eee}td.num{text-align:
right;white-space:nowrap}figure{display:inline-block;vertical-align:top;margin:.5em;
max-width:100%}img{max-width:100%}figcaption{font-size:.85em;color:#555;max-width:40em}
.differs{color:#a40}.reproduced{color:#070}"""


def format_value(v) -> str:
    """A value as table text: 4 significant digits, '–' for none."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return ", ".join(map(str, v))
    return str(v)


def _table(rows: list[dict], columns: list[str] | None = None) -> tuple:
    columns = columns or (list(rows[0]) if rows else [])
    return ("table", columns, [[format_value(r.get(c)) for c in columns] for r in rows])


def report_blocks(metrics: dict, scn: Scenario) -> list[tuple]:
    """The report of a reproduction's ``metrics`` as blocks: ("h", level, text),
    ("p", text), ("table", cols, rows), ("fig", name, caption)."""
    m = metrics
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
              f"{scn.mpc.lattice_spacing}-spaced lattice. The SAC-style variant applies the "
              "mode with the most negative insertion gradient against σ0 instead of "
              "searching; it is greedier and scores worse (KL against the discrete MPC)."),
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
        null_cost = format_value(ctrl.get("zero", {}).get("mean_cost"))
        mpc_cost = format_value(ctrl.get("mpc", {}).get("mean_cost"))
        b += [
            ("h", 2, "Sec. V: actuation first (Algorithm 1)"),
            ("p", f"From the null policy, {len(af['iterations']) - 1} accepted iterations; "
                  f"stopped because {af['stop_reason']}. The final policy costs "
                  f"{format_value(fin.get('eval_cost', fin['mean_cost']))} on the evaluation "
                  "starts "
                  f"(null policy {null_cost}, MPC {mpc_cost}) with "
                  f"{fin['nodes']} FSM nodes, h = {format_value(fin['entropy_nats'])} nats and "
                  f"KL = {format_value(fin['kl_nats'])} nats. J in the table is the line-search "
                  "objective (its own 200 starts); 'eval_cost' is over the evaluation starts."),
            _table(af["iterations"], ["k", "gamma", "mean_cost", "eval_cost", "entropy_nats",
                                      "nodes", "kl_nats", "mean_final_distance"]),
            ("fig", "fig3_line_search", "Fig. 3: σ − γ·d along a line for three step sizes"),
            ("fig", "fig4_chattering", f"Fig. 4: the chattering policy, h = "
                                       f"{format_value(af['chattering']['entropy_nats'])} nats"),
            ("fig", "fig5_actuation_first", "Fig. 5: the iterates of Algorithm 1"),
        ]
    b += _sensor_blocks(m) + _sensing_blocks(m) + _fabrication_blocks(m) + _noise_blocks(m)
    timing = m.get("timing", {})
    if timing:
        b += [("h", 2, "Timing"), _table([{"stage": k, "seconds": v} for k, v in timing.items()])]
    return b


_DESIGN_COLUMNS = ["design", "regions", "entropy_nats", "nodes", "gates", "nor_gates",
                   "logic_depth", "literals",
                   "kl_nats", "mean_cost", "mean_final_distance", "closed_loop_recheck"]


def _design_rows(designs: dict) -> list[dict]:
    rows = []
    for name, rec in designs.items():
        check = rec.get("closed_loop_recheck")
        if isinstance(check, dict):
            check = "equal" if check.get("equal") else "DIFFERS"
        rows.append({**rec, "design": name, "closed_loop_recheck": check})
    return rows


def _sensor_blocks(m: dict) -> list[tuple]:
    sensors, proj = m.get("sensors"), m.get("projections")
    if not sensors or not proj:
        return []
    reg = sensors["regions"]
    trend = sensors.get("trend", {})
    classes = "; ".join("{" + " = ".join(c) + "}" for c in sensors["classes"] if len(c) > 1)
    return [
        ("h", 2, "Sec. VI: sensors, projection (Algorithm 2) and hardware"),
        ("p", f"The library has {sensors['comparators']} comparators of which "
              f"{sensors['distinct']} split the workspace differently ({classes} coincide). "
              f"Exact region counts in D: low {reg['low']}, medium {reg['medium']}, high "
              f"{reg['high']} (the paper reports 9 for medium and 32 for high; the paper does "
              "not state D, and no rectangle we tried gives its counts). Each design is the "
              "Algorithm 1 policy projected onto the regions of its sensors; its logic is "
              "minimised, checked against the truth table, run as Verilog (both forms) against "
              "a self-checking bench, counted in gates by the pinned yosys, and re-simulated "
              "from the minimised logic (the closed-loop re-check) so what is scored is what "
              "is built."),
        _table(_design_rows(proj), _DESIGN_COLUMNS),
        ("p", "Trends as sensors are removed (high → medium → low): h "
              f"{trend.get('entropy_nats_as_sensors_removed', '?')}, mean cost "
              f"{trend.get('mean_cost_as_sensors_removed', '?')}, final distance "
              f"{trend.get('mean_final_distance_as_sensors_removed', '?')}, KL "
              f"{trend.get('kl_nats_as_sensors_removed', '?')}. KL compares where the cells "
              "spend their time with the MPC's occupancy, which is concentrated at the goal: "
              "a design with few regions cannot hover there, so low is the worst, but "
              "between high and medium the difference is within the sampling noise of the "
              "projection (its order swaps with the projection seed)."),
        ("fig", "fig7_sensor_library", "Fig. 7: comparator bisectors, the medium set's "
                                       "regions, all regions"),
        ("fig", "fig9_low_design", "Fig. 9: the low design: sensors, policy, decision "
                                   "diagram, circuit"),
        ("fig", "fig10_high_design", "Fig. 10: the high design"),
        ("fig", "fig11_designs", "Fig. 11: reference policy beside the high, medium and low "
                                 "designs"),
    ]


def _fabrication_blocks(m: dict) -> list[tuple]:
    rows = fabrication_summary(m)
    if not rows:
        return []
    from ..hardware import GENETIC_LIBRARY as lib

    return [
        ("h", 2, "Towards fabrication"),
        ("p", "Each design's logic as a genetic circuit would build it: gates in the generic "
              "library, NOR gates (the logic mapped by ABC onto NOR and NOT only, the gate "
              "set of repressor logic) and depth (NOR/NOT gates on the longest input → "
              "output path), all from the pinned yosys. Genetic fit names what exceeds "
              f"the {lib.name}: at most {lib.inputs} inputs, {lib.outputs} output, "
              f"{lib.nor_gates} NOR/NOT gates and depth {lib.logic_depth} "
              "(docs/method.md §9.4 gives the source). Every hardware directory holds the "
              "same logic as a "
              "truth-table Verilog (cell_logic_case.v), fabrication.json and the design as "
              "an SBOL3 document (design.nt)."),
        _table(rows),
    ]


def _sensing_blocks(m: dict) -> list[tuple]:
    sf = m.get("sensing_first")
    if not sf:
        return []
    cont = sf["continuous"]
    cmp = sf.get("comparison", {})
    rows = [{"design": "continuous", "regions": sf["regions"], **cont}]
    rows += _design_rows({f"{{{k}}}": {**v, "regions": sf["regions"]}
                          for k, v in sf["projections"].items()})
    return [
        ("h", 2, "Sec. VII–VIII: sensing first"),
        ("p", f"All {sf['regions']} regions of the distinct comparators; each region's "
              f"imaginary source location minimises the mean cost of rollouts starting in it "
              f"({cont.get('sweeps')} sweeps, converged: {cont.get('converged')}). The "
              "continuous policy is then projected onto actuator subsets (Algorithm 2) and "
              "each projection goes through the same hardware export. KL is against the "
              "continuous-actuation MPC."),
        _table(rows, _DESIGN_COLUMNS),
        ("p", str(sf.get("trend", {}).get("kl_reading", ""))),
        ("p", str(cmp.get("summary", ""))),
        ("fig", "fig12_sensing_first_regions", "Fig. 12: regions, continuous policy, its "
                                               "projection"),
        ("fig", "fig13_source_locations", "Fig. 13: colour map of source locations; the "
                                          "actuator subsets"),
        ("fig", "fig14_sensing_first_designs", "Fig. 14: the continuous policy beside the "
                                               "three projected designs"),
    ]


def _noise_blocks(m: dict) -> list[tuple]:
    nz = m.get("noise")
    if not nz:
        return []

    def rows(kind: str) -> list[dict]:
        return [{"policy": k, "cost (quiet)": v["cost_quiet"],
                 "cost (noisiest)": v["cost_noisiest"], "ratio": v["ratio"]}
                for k, v in nz[f"{kind}_verdicts"].items()]

    d, s = nz["diffusion"], nz["sensor"]
    fails = [{"design": k, "worst broken actuator": v["worst_failure"],
              "its mean cost": v["worst_failure_mean_cost"],
              "cost with each broken (1..n)": ", ".join(format_value(c)
                                                        for c in v["mean_cost"])}
             for k, v in nz["failures"].items()]
    return [
        ("h", 2, "Beyond the paper: a noisy world"),
        ("p", f"The paper scores designs in a noiseless world. Here each policy runs on "
              f"{nz['n']} seeded starts with translational diffusion D "
              f"({', '.join(map(format_value, d['levels']))}) and, for the sensed designs, "
              f"receptor noise s ({', '.join(map(format_value, s['levels']))}): each "
              "concentration reads c·exp(s·ξ) (docs/method.md §1.1). The sensed designs are "
              "scored as built (their minimised logic decides every code); the discrete MPC "
              "and Algorithm 1's raster read the state. KL is against the discrete MPC "
              "under the same noise. The ratio is the cost at the noisiest level over the "
              "cost in the quiet world: near 1 a design degrades gracefully, large it "
              "collapses."),
        ("fig", "noise_diffusion", "Robustness to diffusion: cost, final distance and KL"),
        _table(rows("diffusion")),
        ("fig", "noise_sensor", "Robustness to sensor noise: cost, final distance and KL"),
        _table(rows("sensor")),
        ("p", "Each sensed design with each single actuator broken (no force; the design "
              "does not know):"),
        _table(fails),
    ]


def _img_tag(paths: list[Path], name: str) -> str:
    png = next((p for p in paths if p.suffix == ".png"), None)
    if png is None:
        return ""
    data = base64.b64encode(png.read_bytes()).decode()
    return f'<img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return text == "–"
    return True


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
                           " class='differs'" if c.startswith("differs") else
                           " class='num'" if _is_number(c) else "")
                    cells.append(f"<td{cls}>{html.escape(c)}</td>")
                body.append("<tr>" + "".join(cells) + "</tr>")
            out.append(f"<table><tr>{head}</tr>{''.join(body)}</table>")
        elif kind == "fig" and figures.get(blk[1]):  # none where no figures were drawn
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


def write_report(out: Path, metrics: dict, figures: dict[str, list[Path]],
                 scn: Scenario) -> None:
    """Write ``report.html`` (self-contained) and ``report.md`` into ``out``: a
    reproduction's ``metrics`` and its ``figures`` (name → files)."""
    blocks = report_blocks(metrics, scn)
    if not any(figures.values()):
        blocks.insert(2, ("p", "This run drew no figures (`cyberfree reproduce --no-figures`)."))
    write_text(out / "report.html", _render_html(blocks, figures))
    write_text(out / "report.md", _render_md(blocks, figures))
