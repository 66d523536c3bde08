"""Run reports: summary tables, loss curves and rollout videos in one HTML page."""

from xrobot.report.html import svg_line_chart, write_report

__all__ = ["svg_line_chart", "write_report"]
