"""Launching, supervising, breaking and reporting runs; the ``anicov`` command line."""
