"""The colours of modes, the same in every figure and hardware diagram (no matplotlib)."""

from __future__ import annotations

__all__ = ["MODE_COLORS"]

#: σ0 light grey, σ1..σ6 distinct hues; used by every figure and by the hardware diagrams
MODE_COLORS: dict[int, str] = {
    0: "#d9d9d9", 1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c",
    4: "#d62728", 5: "#9467bd", 6: "#8c564b", 7: "#e377c2", 8: "#17becf", 9: "#bcbd22",
}
