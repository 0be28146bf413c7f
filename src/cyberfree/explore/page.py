"""``explorer.html``: a standalone Bokeh page of a sweep (no network needed).

Every design is a point; the axes are chosen among the objectives; the front is drawn on
top; the paper's designs (for the paper's cell) and the baselines (σ0, discrete MPC) are
marked. Clicking a front point shows its sensors, actuators and modes (the cell model's
names), regions picture, metrics, logic and where its hardware is; any other point shows
its metrics and the command that exports it.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..scenario import Scenario
from ..sensors import region_map, sensed_regions
from .front import OBJECTIVES, PARTS, Front
from .space import DesignSpace

__all__ = ["write_page", "regions_svg", "regions_picture"]

_MODE_COLORS = {0: "#d9d9d9", 1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c", 4: "#d62728",
                5: "#9467bd", 6: "#8c564b", 7: "#e377c2", 8: "#17becf", 9: "#bcbd22"}


def _colour(mode: int) -> str:
    return _MODE_COLORS.get(mode, "#444444")


def regions_picture(scn: Scenario, sensors, table: Mapping[int, int]) -> str:
    """A design's regions as HTML: the map of D (:func:`regions_svg`) for a cell that senses
    its position alone; for another cell (whose regions depend on more than its position,
    so have no map) each read code with its mode and its share of the sampled states."""
    if scn.cell_model.senses_position_only():
        return regions_svg(scn, sensors, table)
    rmap = sensed_regions(scn, sensors)
    names = scn.cell_model.mode_names(scn)
    share = np.asarray(rmap.areas) / float(np.sum(rmap.areas))
    rows = "".join(
        f'<tr><td>{int(c)}</td><td style="background:{_colour(int(table.get(int(c), 0)))}">'
        f'{html.escape(names[int(table.get(int(c), 0))])}</td><td>{s:.1%}</td></tr>'
        for c, s in zip(rmap.codes, share, strict=True))
    return ('<div style="max-height:220px;overflow-y:auto"><table style="font-size:11px">'
            '<tr><th>code</th><th>mode</th><th>states</th></tr>' + rows + '</table></div>')


def regions_svg(scn: Scenario, sensors, table: Mapping[int, int], width: int = 200) -> str:
    """The regions of D under ``sensors``, each filled with its mode's colour, as SVG."""
    rmap = region_map(scn, sensors)
    names = scn.cell_model.mode_names(scn)
    (x0, x1), (y0, y1) = scn.bounds
    scale = width / (x1 - x0)
    height = int(round((y1 - y0) * scale))
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}">']
    for code, poly in zip(rmap.codes, rmap.polygons, strict=True):
        pts = " ".join(f"{(x - x0) * scale:.1f},{(y1 - y) * scale:.1f}" for x, y in poly)
        mode = int(table.get(int(code), 0))
        parts.append(f'<polygon points="{pts}" fill="{_colour(mode)}" stroke="#333" '
                     f'stroke-width="0.6"><title>code {int(code)}: '
                     f'{html.escape(names[mode])}</title></polygon>')
    for k, (sx, sy) in enumerate(scn.source_xy, start=1):
        cx, cy = (sx - x0) * scale, (y1 - sy) * scale
        parts.append(f'<circle cx="{cx:.1f}" cy="{cy:.1f}" r="6" fill="white" stroke="black"/>'
                     f'<text x="{cx:.1f}" y="{cy + 3.5:.1f}" font-size="9" '
                     f'text-anchor="middle">{k}</text>')
    gx, gy = scn.goal_state[:2]
    parts.append(f'<text x="{(gx - x0) * scale:.1f}" y="{(y1 - gy) * scale + 4:.1f}" '
                 'font-size="13" text-anchor="middle">★</text></svg>')
    return "".join(parts)


def _column(cols: Mapping[str, np.ndarray], objective: str) -> np.ndarray:
    return np.asarray(cols[OBJECTIVES[objective][0]], dtype=float)


def _baseline_value(rec: Mapping, objective: str) -> float | None:
    key = OBJECTIVES[objective][0]
    if key == PARTS:
        a, b = rec.get("n_sensors"), rec.get("n_actuators")
        return None if a is None or b is None else float(a + b + rec.get("memory_bits", 0))
    v = rec.get(key)
    return None if v is None else float(v)


def write_page(path: Path, scn: Scenario, space: DesignSpace, cols: Mapping[str, np.ndarray],
               front: Front, groups: Sequence[dict], named: Mapping[str, dict | None],
               baselines: Mapping[str, Mapping], front_rows: Mapping[int, dict], *,
               store_dir: Path) -> Path:
    """Write the explorer page for a sweep (atomically) and return its path."""
    from bokeh.embed import file_html
    from bokeh.layouts import column, row
    from bokeh.models import (
        ColumnDataSource,
        CustomJS,
        Div,
        HoverTool,
        Select,
        Span,
        TapTool,
    )
    from bokeh.plotting import figure
    from bokeh.resources import INLINE

    from ..io import write_text

    # worst_failure only when the sweep scored it
    objs = [o for o in OBJECTIVES if o != "worst_failure" or o in front.objectives]
    x0, y0 = front.objectives[0], front.objectives[1]
    ids = np.asarray(cols["id"], dtype=np.int64)
    on = np.asarray(front.on_front, dtype=bool)
    data = {o: _column(cols, o) for o in objs}
    labels = [space.label(int(i)) for i in ids]

    def source(mask: np.ndarray) -> ColumnDataSource:
        return ColumnDataSource({
            **{o: data[o][mask] for o in objs}, "x": data[x0][mask], "y": data[y0][mask],
            "label": [lab for lab, m in zip(labels, mask, strict=True) if m],
            "se": np.asarray(cols["mean_cost_se"], dtype=float)[mask]})

    rest_src, front_src = source(~on), source(on)
    # an actuator subset as the page names it: the cell's actuators and the modes they make
    subsets = {",".join(map(str, space.actuators_of(m))): _subset_text(scn, space, m)
               for m in space.actuator_masks()}
    # details of front designs: regions picture (one per sensor set and table), logic,
    # where the hardware is, the fresh-seed scores, the designs sharing the score vector
    group_of = {lab: g for g in groups for lab in g["designs"]}
    pictures: dict[str, str] = {}
    details: dict[str, dict] = {}
    for i, rec in front_rows.items():
        lab = space.label(i)
        s_mask, _ = space.split_id(i)
        key = f"{s_mask}:{json.dumps(rec['table'], sort_keys=True)}"
        if key not in pictures:
            pictures[key] = regions_picture(scn, space.sensors_of(s_mask), rec["table"])
        group = group_of[lab]
        details[lab] = {"picture": key, "logic": _logic_html(store_dir, rec["hardware"]),
                        "hardware": rec["hardware"] or "not built", "gates": rec["gates"],
                        "nor_gates": rec.get("nor_gates"), "logic_depth": rec.get("logic_depth"),
                        "fresh": rec["fresh"], "group_size": len(group["designs"])}
    present = {n: r for n, r in named.items() if r is not None}
    named_src = ColumnDataSource({
        **{o: [_baseline_value(r["metrics"], o) for r in present.values()] for o in objs},
        "x": [_baseline_value(r["metrics"], x0) for r in present.values()],
        "y": [_baseline_value(r["metrics"], y0) for r in present.values()],
        "label": [f"paper: {n} ({r['design']})" for n, r in present.items()]})
    base_vals = {name: {o: _baseline_value(rec, o) for o in objs}
                 for name, rec in baselines.items()}

    tips = [("design", "@label"), ("h (nats)", "@entropy{0.000}"), ("KL", "@kl{0.000}"),
            ("cost", "@cost{0.0} ± @se{0.0}"), ("final distance", "@final_distance{0.000}"),
            ("regions", "@regions")]
    p = figure(width=760, height=560, tools="pan,wheel_zoom,box_zoom,reset,tap",
               title=f"{len(ids)} designs of {scn.name}: front over "
                     f"{', '.join(front.objectives)} ({int(on.sum())} designs)",
               name="explorer-plot", output_backend="canvas")
    p.xaxis.axis_label = OBJECTIVES[x0][1]
    p.yaxis.axis_label = OBJECTIVES[y0][1]
    r_rest = p.scatter("x", "y", source=rest_src, size=3, color="#b8b8b8", alpha=0.5,
                       legend_label="design", name="designs")
    r_front = p.scatter("x", "y", source=front_src, size=8, color="#d62728",
                        line_color="black", legend_label="front", name="front")
    r_named = p.scatter("x", "y", source=named_src, size=14, marker="diamond",
                        fill_alpha=0.0, line_color="#1f77b4", line_width=2.5,
                        legend_label="paper's designs", name="named")
    spans = {}
    for name, colour, dash in (("sigma0", "#ff7f0e", "dashed"), ("mpc", "#2ca02c", "dotted")):
        v = base_vals[name][y0]
        spans[name] = Span(location=v if v is not None else 0.0, dimension="width",
                           line_color=colour, line_dash=dash, line_width=2,
                           visible=v is not None)
        p.add_layout(spans[name])
    p.legend.location = "top_right"
    p.legend.click_policy = "hide"
    # hover names front and paper designs only: over tens of thousands of overlapping grey
    # points a tooltip would list dozens at once (a click shows any point)
    p.add_tools(HoverTool(renderers=[r_front, r_named], tooltips=tips))
    p.select_one(TapTool).renderers = [r_front, r_rest]
    legend_text = ("σ0 (orange dashed): " + _fmt_baseline(baselines["sigma0"])
                   + "<br>discrete MPC (green dotted): " + _fmt_baseline(baselines["mpc"]))
    info = Div(text="<p>Click a point for its details.</p>", width=420, name="details")
    note = Div(text=f"<p style='font-size:12px'>{legend_text}</p>", width=760)
    xsel = Select(title="x axis", value=x0, options=objs, name="x-axis")
    ysel = Select(title="y axis", value=y0, options=objs, name="y-axis")
    axis_js = CustomJS(args=dict(srcs=[rest_src, front_src, named_src], xsel=xsel, ysel=ysel,
                                 xaxis=p.xaxis[0], yaxis=p.yaxis[0], spans=spans,
                                 base=base_vals,
                                 names={o: OBJECTIVES[o][1] for o in objs}), code="""
        for (const s of srcs) {
            const d = Object.assign({}, s.data);
            d.x = s.data[xsel.value]; d.y = s.data[ysel.value];
            s.data = d;
        }
        xaxis.axis_label = names[xsel.value]; yaxis.axis_label = names[ysel.value];
        for (const k of Object.keys(spans)) {
            const v = base[k][ysel.value];
            spans[k].visible = v !== null; if (v !== null) spans[k].location = v;
        }
    """)
    xsel.js_on_change("value", axis_js)
    ysel.js_on_change("value", axis_js)
    export_cmd = f"cyberfree export {html.escape(str(store_dir))} --design"
    show_js = CustomJS(args=dict(front=front_src, rest=rest_src, info=info, details=details,
                                 pictures=pictures, cmd=export_cmd, subsets=subsets), code="""
        const f = (v, n) => (v === null || v === undefined || Number.isNaN(v)) ? '–'
                                                                  : Number(v).toFixed(n);
        function metrics(s, i) {
            const d = s.data;
            return `<table>
              <tr><td>regions</td><td>${d.regions[i]}</td></tr>
              <tr><td>h</td><td>${f(d.entropy[i], 3)} nats</td></tr>
              <tr><td>KL</td><td>${f(d.kl[i], 3)} nats</td></tr>
              <tr><td>mean cost</td><td>${f(d.cost[i], 1)} ± ${f(d.se[i], 1)}</td></tr>
              <tr><td>final distance</td><td>${f(d.final_distance[i], 3)}</td></tr></table>`;
        }
        function show(s, onFront) {
            const sel = s.selected.indices;
            if (!sel.length) return false;
            const i = sel[0], lab = s.data.label[i];
            const [sens, acts] = lab.split(':');
            let out = `<h3 class="design-label">${lab}</h3>
                <p><b>sensors</b> ${sens}<br>${subsets[acts]}</p>` + metrics(s, i);
            if (onFront) {
                const d = details[lab];
                out += `<p class="front-tag"><b>on the front</b>` +
                    (d.group_size > 1 ? ` (${d.group_size} designs share these scores)` : '') +
                    `</p>${pictures[d.picture]}<p><b>fresh seed</b>:
                    cost ${f(d.fresh.mean_cost, 1)}, KL ${f(d.fresh.kl_nats, 3)},
                    h ${f(d.fresh.entropy_nats, 3)}</p>
                    <p><b>logic</b><br><code>${d.logic}</code></p>
                    <p><b>gates</b> ${f(d.gates, 0)}, <b>NOR/NOT</b> ${f(d.nor_gates, 0)},
                    <b>depth</b> ${f(d.logic_depth, 0)}<br><b>hardware</b>
                    <code>${d.hardware}</code></p>`;
            }
            out += `<p><b>export</b><br><code>${cmd} "${lab}" --out DIR</code></p>`;
            info.text = out;
            return true;
        }
        if (!show(front, true)) show(rest, false);
    """)
    front_src.selected.js_on_change("indices", show_js)
    rest_src.selected.js_on_change("indices", show_js)
    layout = row(column(row(xsel, ysel), p, note), info)
    text = file_html(layout, INLINE, title=f"cyberfree explorer: {scn.name}")
    write_text(path, text)
    return path


def _subset_text(scn: Scenario, space: DesignSpace, a_mask: int) -> str:
    """``actuators 1 propulsion, 2 torque; modes σ0, run, left, right`` (HTML)."""
    names = scn.cell_model.mode_names(scn)
    acts = ", ".join(f"{a} {space.actuator_names[a - 1]}" for a in space.actuators_of(a_mask))
    modes = ", ".join(names[m] for m in space.modes_of(a_mask))
    return f"<b>actuators</b> {html.escape(acts)}<br><b>modes</b> {html.escape(modes)}"


def _fmt_baseline(rec: Mapping) -> str:
    h = rec.get("entropy_nats")
    return (f"h {'–' if h is None else f'{h:.3f}'}, KL {rec['kl_nats']:.3f}, "
            f"cost {rec['mean_cost']:.1f}, final distance {rec['mean_final_distance']:.3f}")


def _logic_html(store_dir: Path, hardware: str | None) -> str:
    """The minimised logic recorded beside a front design's hardware."""
    if not hardware:
        return "–"
    try:
        logic = json.loads((store_dir / hardware / "hardware.json").read_text())["logic"]
    except (OSError, KeyError, ValueError):
        return "–"
    return "<br>".join(html.escape(f"{k} = {v}") for k, v in logic.items()) or "σ0 everywhere"
