"""anicov: distributed coverage control with anisotropic (elliptic) sensors.

`anicov.geometry` is the pure math; `anicov.wire` is the contract between processes.
"""

__version__ = "0.1.0"
