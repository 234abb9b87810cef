"""PETSc TS driver, run pipeline, benchmark and command line."""
