"""
Analysis of recorded runs, without rclpy: the paper's Table 1 per loop, timing, plots, reports.

:func:`~resonant_ctrl.analysis.report.analyze` reads a bag into a
:class:`~resonant_ctrl.analysis.report.Analysis`;
:func:`~resonant_ctrl.analysis.report.write_report` writes ``report.md``, ``report.json`` and
the figures.
"""

from resonant_ctrl.analysis.report import Analysis, analyze, write_report
from resonant_ctrl.analysis.table import (
    LoopStats,
    PAPER_TABLE1_MM,
    TopicNames,
    TrackingTable,
)
from resonant_ctrl.analysis.timing import ControlTiming, TimingReport, TopicTiming

__all__ = [
    'Analysis', 'analyze', 'write_report', 'LoopStats', 'PAPER_TABLE1_MM', 'TopicNames',
    'TrackingTable', 'ControlTiming', 'TimingReport', 'TopicTiming',
]
