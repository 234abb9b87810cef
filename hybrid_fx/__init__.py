"""hybrid-fx: hybrid particle-finite element simulation of hypervelocity impact.

Internal units everywhere: cm, g, µs, Mbar, kK (see :mod:`hybrid_fx.units`).
"""

__version__ = "0.1.0"

try:  # The PyPI DOLFINx wheel must be set up before dolfinx or petsc4py are imported.
    import dolfinx_solver  # noqa: F401
except ImportError:  # DOLFINx from conda, Spack, a module or a container: nothing to do
    pass
