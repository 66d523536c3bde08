"""Run reports: summary tables, loss curves and rollout videos in one HTML page."""

from xrobot.report.html import svg_line_chart, write_report
from xrobot.report.rundir import RunDir

__all__ = ["RunDir", "svg_line_chart", "write_report"]
