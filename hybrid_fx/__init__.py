"""hybrid-fx: hybrid particle-finite element simulation of hypervelocity impact.

Internal units everywhere: cm, g, µs, Mbar, kK (see :mod:`hybrid_fx.units`).
"""

__version__ = "0.1.0"
