"""Numbers shared by the package and its command line, importable without JAX (the CLI's
``--help`` shows them before anything heavy is imported)."""

DEFAULT_DT = 0.0025  # s, the RK4 step; chosen by jaxbrach report dt-convergence
#                     (results/dt_convergence.md)
