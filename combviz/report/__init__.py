"""Reports and design comparisons from a run's plain results (an adapter, not physics).

* ``write_report(out_dir, *, summary, finger_volumes_mm3, worst_finger, worst_map,
  finger1_series, title)`` -> ``out_dir/report.md`` + PNG figures beside it, and
  ``report.html``: the same report with its figures embedded (self-contained).
* ``write_comparison(out_dir, *, a, b, name_a, name_b)`` -> ``comparison.md``,
  ``comparison.csv``, ``comparison.html``.

Inputs are dicts and numpy arrays (a summary as written to ``summary.json``, with the wear
keys of each group: ``mean_load_n``, ``mean_rubbing_velocity_m_s``, ``mean_lv_w``,
``wear_rate_mm3_per_h``, ``wear_depth_mm``, ``service_hours``, ``limit_mm``,
``hours_to_limit``, ``driver``, ``driver_numbers``; top level ``inspection_interval_h``,
``interval_set_by``, ``settings``, ``steady``, ``operating_point``, ``contacts``,
``assumptions``).  Missing or null values show as "—".  Figures use matplotlib ``Figure``
objects on the Agg canvas; nothing global (pyplot state, rcParams, backend) is changed.
The physics core must not import this package.
"""

from .compare import write_comparison
from .report import write_report

__all__ = ["write_report", "write_comparison"]
