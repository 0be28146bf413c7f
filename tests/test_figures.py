"""Shared figures are drawn from results and written as PNG and SVG."""

import io
import re
import struct

import numpy as np
import pytest

import cyberfree as cf
from cyberfree import figures
from cyberfree.figures import plot_fsm, plot_policy_map, plot_trajectories, save_figure, save_plot


def test_common_figures_are_written(tmp_path, scn):
    small = scn.with_changes(montecarlo={"n_eval": 30})
    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)
    ev = cf.evaluate(small, pol, reference=None)
    for name, fig in {
        "map": plot_policy_map(scn, pol, title="map"),
        "fsm": plot_fsm(scn, pol, ev.states, title="fsm"),
        "traj": plot_trajectories(scn, ev.states, title="traj"),
    }.items():
        paths = save_figure(fig, tmp_path / name)
        assert [p.suffix for p in paths] == [".png", ".svg"]
        assert all(p.stat().st_size > 1000 for p in paths)
        assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))


def test_figures_in_background_are_the_figures_drawn_here(tmp_path, scn):
    """A figure handed to the background writer is written, byte for byte the PNG drawn in
    this process, by the end of the block; one that cannot be pickled is drawn here."""
    import threading

    import matplotlib.pyplot as plt

    from cyberfree.figures import figures_in_background

    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)
    save_figure(plot_policy_map(scn, pol, title="map"), tmp_path / "here", formats=["png"])
    odd = plt.figure()
    odd.lock = threading.Lock()  # not picklable
    with figures_in_background():
        paths = save_figure(plot_policy_map(scn, pol, title="map"), tmp_path / "there",
                            formats=["png"])
        save_figure(odd, tmp_path / "odd", formats=["png"])
        # built there too: only the plot function and its inputs cross
        built = save_plot(tmp_path / "built", plot_policy_map, scn, pol, title="map",
                          formats=["png"])
        # an input that cannot be pickled: built and drawn here
        save_plot(tmp_path / "local", _titled, scn, pol, threading.Lock(), formats=["png"])
        assert (tmp_path / "local.png").exists()
    assert paths == [tmp_path / "there.png"] and built == [tmp_path / "built.png"]
    assert paths[0].read_bytes() == (tmp_path / "here.png").read_bytes()
    assert built[0].read_bytes() == (tmp_path / "here.png").read_bytes()
    assert (tmp_path / "odd.png").stat().st_size > 0
    assert (tmp_path / "local.png").read_bytes() == (tmp_path / "here.png").read_bytes()


BY_NAME = """
import sys
from pathlib import Path
import numpy as np
import cyberfree as cf
from cyberfree.figures import figures_in_background, save_plot
from cyberfree.hardware import design_from_policy, export_design
from cyberfree.scenario import paper_scenario

if __name__ == "__main__":
    out = Path(sys.argv[1])
    scn = paper_scenario()
    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)
    logic = design_from_policy(["1/2", "1/3"], [0, 1, 3], {0: 1, 1: 2, 3: 1}, [1, 2])
    with figures_in_background(1):
        save_plot(out / "named", "common.plot_policy_map", scn, pol, title="map",
                  formats=["png"])
        export_design(logic, out / "hw")
    drawing = [m for m in ("matplotlib", "schemdraw", "sbol3") if m in sys.modules]
    print("loaded:", ",".join(drawing) or "none")
"""


def test_figures_and_drawings_handed_over_by_name_load_no_matplotlib_here(tmp_path, scn):
    """A plot named under cyberfree.figures is imported, built and drawn by the writer; a
    hardware export's diagrams and SBOL3 document are made there too: the caller loads none
    of matplotlib, schemdraw or sbol3, and every file is there when the block ends, the
    figure the same PNG as the function's drawn here."""
    import subprocess
    import sys

    from cyberfree.hardware import EXPORT_FILES

    script = tmp_path / "by_name.py"
    script.write_text(BY_NAME, encoding="utf-8")
    run = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["loaded:", "none"]
    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)
    here = save_plot(tmp_path / "here", "common.plot_policy_map", scn, pol, title="map",
                     formats=["png"])
    assert (tmp_path / "named.png").read_bytes() == here[0].read_bytes()
    assert sorted(p.name for p in (tmp_path / "hw").iterdir()) == sorted(EXPORT_FILES.values())


def test_an_unknown_plot_name_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="no plot function 'sensors.nothing'"):
        save_plot(tmp_path / "x", "sensors.nothing")
    with pytest.raises(ValueError, match="no plot function 'nothing'"):
        save_plot(tmp_path / "x", "nothing")


def _titled(scn, pol, _lock):
    return plot_policy_map(scn, pol, title="map")


@pytest.mark.parametrize("layout", ["figure's", "engine-free"])
def test_a_saved_raster_is_matplotlibs_tight_crop_to_the_byte(tmp_path, scn, layout):
    """The crop is laid out once for every format; the PNG is still the file
    ``savefig(bbox_inches="tight")`` writes, for a figure whose title and legend reach
    past its axes, laid out by the figure's ``tight_layout()`` or by the one that leaves
    no layout engine behind."""
    import matplotlib.pyplot as plt

    pol = cf.RasterPolicy(np.array([[1, 2], [3, 4], [5, 6]]), scn.bounds)

    def drawn(engine_free=False):
        fig, axes = plt.subplots(1, 2, figsize=(5, 3))
        plot_policy_map(scn, pol, ax=axes[0], title="map")
        axes[1].plot([0, 1], [1, 0], label="a line with a long label")
        axes[1].legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
        fig.suptitle("a title above every axes", y=1.08)
        if engine_free:
            assert figures.tight_layout(fig).get_layout_engine() is None
        else:
            fig.tight_layout()
        return fig

    ref = io.BytesIO()
    fig = drawn()
    fig.savefig(ref, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    png, svg = save_figure(drawn(layout == "engine-free"), tmp_path / "crop", dpi=90)
    assert png.read_bytes() == ref.getvalue()
    # the vector file has the same crop: its width in points is the raster's in pixels
    width_px = struct.unpack(">I", png.read_bytes()[16:20])[0]
    width_pt = float(re.search(rb'width="([0-9.]+)pt"', svg.read_bytes()).group(1))
    assert abs(width_pt / 72 - width_px / 90) < 2 / 90


def test_fsm_edges_draw_as_networkx_draws_them():
    """The FSM edges skip the data-limits update networkx's ``add_patch`` makes; the panel
    sets its own limits, so the raster is networkx's own to the byte."""
    import networkx as nx
    from matplotlib.figure import Figure

    from cyberfree.figures.common import draw_fsm_edges

    g = nx.DiGraph([(0, 1), (1, 2), (2, 0), (1, 3)])
    layout = {0: (0.5, 0.5), 1: (2.5, 1.0), 2: (1.0, 3.0), 3: (3.5, 5.5)}

    def png(draw) -> bytes:
        fig = Figure(figsize=(2, 3))
        ax = fig.add_subplot()
        draw(ax)
        ax.set_xlim(0, 4)
        ax.set_ylim(0, 6)
        assert "_update_patch_limits" not in vars(ax)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=80)
        return buf.getvalue()

    ours = png(lambda ax: draw_fsm_edges(g, layout, ax))
    theirs = png(lambda ax: nx.draw_networkx_edges(g, layout, ax=ax, width=0.6, alpha=0.5,
                                                   arrowsize=6, edge_color="#444444"))
    assert ours == theirs


def test_every_plot_the_package_names_is_a_plot_function():
    """The stages name their plots (``save_plot(path, "sensors.design_figure", ...)``); each
    name resolves to a function under cyberfree.figures."""
    from pathlib import Path

    from cyberfree.figures.writer import plot_function

    src = Path(cf.__file__).parent
    pattern = re.compile(r'save_plot\(\s*[^,()]+(?:\([^()]*\))?[^,()]*,\s*"([a-z_]+\.[a-z_]+)"')
    names = {m.group(1) for f in src.rglob("*.py")
             for m in pattern.finditer(f.read_text(encoding="utf-8"))}
    assert len(names) >= 11, names
    for name in sorted(names):
        assert callable(plot_function(name)), name
