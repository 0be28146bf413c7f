"""Pages from a reproduction: a self-contained ``report.html`` and ``report.md``."""

from .html import write_report

__all__ = ["write_report"]
