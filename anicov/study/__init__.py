"""Centralized numerical studies (``anicov study``): the paper's Section 5, and beyond it.

Beyond Section 5: orientation as a control variable (Remark 4) with heterogeneous sensors,
and densities that move, tracked by Lloyd's descent or the ``tvd`` law.

- :mod:`~anicov.study.config`: study TOML files, loaded and validated.
- :mod:`~anicov.study.simulate`: the pure simulation (positions and orientations in,
  histories out; exact cells for equal sensors, the certified quadtree otherwise), and
  :func:`~anicov.study.simulate.track` in continuous time for moving densities.
- :mod:`~anicov.study.runner`: a whole study (runs, sweeps, comparisons) as data.
- :mod:`~anicov.study.figures`: the paper's Figs. 6-11 and the orientation comparison's
  figures from that data (matplotlib, Agg).
- :mod:`~anicov.study.cli`: the command.
"""
