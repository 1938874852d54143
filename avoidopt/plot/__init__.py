"""Figures of result and episode records (matplotlib; ``interactive.view3d`` with plotly)."""

from avoidopt.plot.figures import plot_episode, plot_record, plot_result
from avoidopt.plot.surfaces import pv_surface

__all__ = ["plot_episode", "plot_record", "plot_result", "pv_surface"]
