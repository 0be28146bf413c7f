"""Two sweeps' fronts side by side: ``cyberfree compare STORE STORE`` (docs/explore.md
§11).

Each store's exact front over the objectives both were ranked on; both hypervolumes taken
on one normalisation (the union of the two fronts' ideal and nadir points, reference point
1.1 as for one front), so the numbers compare; how many members of each front the other
front dominates; and a figure of both.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .front import DEFAULT_OBJECTIVES, OBJECTIVES, REFERENCE_POINT, parse_objectives
from .store import Store, StoreError

__all__ = ["compare_stores", "dominated_count"]


def dominated_count(points: np.ndarray, by: np.ndarray) -> int:
    """How many rows of ``points`` some row of ``by`` dominates (≤ in all, < in one)."""
    points, by = np.asarray(points, dtype=float), np.asarray(by, dtype=float)
    if len(points) == 0 or len(by) == 0:
        return 0
    le = np.all(by[None, :, :] <= points[:, None, :], axis=2)
    lt = np.any(by[None, :, :] < points[:, None, :], axis=2)
    return int(np.any(le & lt, axis=1).sum())


def _front_values(directory: Path, objectives: Sequence[str] | None):
    from .sweep import front_of_store

    store = Store.open(directory)
    try:
        run = store.run_values()
        objs = tuple(objectives) if objectives else tuple(run.get("objectives",
                                                                  DEFAULT_OBJECTIVES))
        if store.count() == 0:
            raise StoreError(f"{directory}: the store holds no designs")
        front, cols = front_of_store(store, objs)
        record = store.table_record()
    finally:
        store.close()
    labels = [space_label(cols, k) for k in np.flatnonzero(front.on_front)]
    return objs, front.values[front.on_front], labels, record


def space_label(cols: dict, k: int) -> str:
    return f"{cols['sensors'][k]}:{cols['actuators'][k]}"


def compare_stores(first: str | Path, second: str | Path, *,
                   objectives: str | Sequence[str] | None = None,
                   figure: str | Path | None = None) -> dict:
    """Hypervolumes of both stores' fronts on the union's ideal and nadir, how many of each
    front the other dominates; with ``figure``, a PNG of both (``STEM.png``)."""
    objs = None if objectives is None else parse_objectives(objectives)
    a_dir, b_dir = Path(first), Path(second)
    a_objs, a, a_labels, a_rec = _front_values(a_dir, objs)
    b_objs, b, b_labels, b_rec = _front_values(b_dir, objs or a_objs)
    if a_objs != b_objs:
        raise StoreError(f"{b_dir}: ranked on {','.join(b_objs)}, {a_dir} on "
                         f"{','.join(a_objs)}; give --objectives to compare on the same ones")
    import moocore

    union = np.vstack([a, b])
    ideal, nadir = union.min(axis=0), union.max(axis=0)
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    ref = np.full(len(a_objs), REFERENCE_POINT)

    def hv(v: np.ndarray) -> float:
        return float(moocore.hypervolume((v - ideal) / span, ref=ref))

    names = [str(a_dir), str(b_dir)]
    if names[0] == names[1]:
        names = [f"{names[0]} (1)", f"{names[1]} (2)"]
    out = {"objectives": list(a_objs), "ideal": ideal.tolist(), "nadir": nadir.tolist(),
           "reference_point": [REFERENCE_POINT] * len(a_objs),
           "stores": [
               {"store": names[0], **a_rec, "front_designs": int(len(a)),
                "hypervolume": hv(a), "dominated_by_other": dominated_count(a, b)},
               {"store": names[1], **b_rec, "front_designs": int(len(b)),
                "hypervolume": hv(b), "dominated_by_other": dominated_count(b, a)}]}
    if figure is not None:
        from ..figures.tables import compare_figure
        from ..figures.writer import save_figure

        fig = compare_figure({names[0]: a, names[1]: b}, a_objs,
                             [OBJECTIVES[o][1] for o in a_objs])
        out["figure"] = str(save_figure(fig, Path(figure).with_suffix(""),
                                        formats=("png",))[0])
    return out
