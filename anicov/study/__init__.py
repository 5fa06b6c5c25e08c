"""Centralized numerical studies of the paper's Section 5 (``anicov study``).

- :mod:`~anicov.study.config`: study TOML files, loaded and validated.
- :mod:`~anicov.study.simulate`: the pure simulation (positions in, histories out).
- :mod:`~anicov.study.runner`: a whole study (runs, sweeps, comparisons) as data.
- :mod:`~anicov.study.figures`: the paper's Figs. 6-11 from that data (matplotlib, Agg).
- :mod:`~anicov.study.cli`: the command.
"""
