"""Solvers as objects: what :func:`jaxbrach.simulate` integrates with (thesis §3.3).

* :class:`RK4` — classical fourth-order Runge–Kutta at a fixed step ``dt`` (the thesis's
  integrator), sampled every step. A switched controller's mode changes (the tailored
  phase machine) and the palm's release of the holding bar are located inside the step
  (``_switched``), so no step integrates across a jump of the torque or the palm force.
* :class:`Adaptive` — diffrax's error-controlled embedded pair (Dopri8 by default) with a
  PID step-size controller, sampled every ``dt`` s; for smooth controllers (open-loop
  control points, free swings, joint-limit springs). A switched controller is refused:
  its switching surfaces are events that this solver does not locate.

Both are immutable pytrees (``dt``, ``rtol``, ``atol`` are arrays ``jit`` traces, so a new
step does not recompile); what is structural (the method, ``max_steps``) is static. A
solver that cannot honour an option of :func:`simulate` refuses it by name.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import numpy as np

from .._defaults import DEFAULT_DT

#: |lambda dt| up to which classical RK4 is stable on the negative real axis (the root of
#: 1 + z + z^2/2 + z^3/6 + z^4/24 = 1 near -2.785) and on the imaginary axis (2 sqrt 2).
RK4_REAL_BOUND = 2.785293563405282
RK4_IMAG_BOUND = 2.0 * math.sqrt(2.0)

ADAPTIVE_METHODS = ("dopri8", "tsit5", "dopri5")


def _positive(name: str, value, what: str):
    if isinstance(value, jax.core.Tracer):  # traced (a step under jit or grad): kept as is
        return value
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {what}, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: expected {what}, got {value!r}")
    return v


class RK4(eqx.Module):
    """Fixed-step classical RK4 with located events; ``dt`` s, the step and sample spacing."""

    dt: float

    def __init__(self, dt: float = DEFAULT_DT):
        self.dt = _positive("RK4.dt", dt, "a positive step in s")

    @property
    def name(self) -> str:
        return "rk4"

    def describe(self) -> dict:
        return {"solver": "rk4", "dt_s": float(self.dt)}

    def halved(self) -> RK4:
        """The same method at half the step (the convergence checks)."""
        return RK4(float(self.dt) / 2)


class Adaptive(eqx.Module):
    """Error-controlled embedded Runge–Kutta (diffrax), sampled every ``dt`` s.

    ``rtol``/``atol`` bound the local error of q (rad), qd (rad/s) and the work W (J);
    ``method`` one of :data:`ADAPTIVE_METHODS`; ``max_steps`` caps accepted plus rejected
    steps of the whole solve.
    """

    rtol: float
    atol: float
    dt: float
    method: str = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)

    def __init__(self, rtol: float = 1e-9, atol: float | None = None, *,
                 dt: float = DEFAULT_DT, method: str = "dopri8", max_steps: int = 1_000_000):
        self.rtol = _positive("Adaptive.rtol", rtol, "a positive relative tolerance")
        self.atol = _positive("Adaptive.atol", self.rtol if atol is None else atol,
                              "a positive absolute tolerance")
        self.dt = _positive("Adaptive.dt", dt, "a positive sample spacing in s")
        if method not in ADAPTIVE_METHODS:
            raise ValueError(f"Adaptive.method: expected one of {list(ADAPTIVE_METHODS)}, "
                             f"got {method!r}")
        self.method = method
        if not (isinstance(max_steps, int | np.integer) and max_steps >= 1):
            raise ValueError(f"Adaptive.max_steps: expected a positive integer, got "
                             f"{max_steps!r}")
        self.max_steps = int(max_steps)

    @property
    def name(self) -> str:
        return self.method

    def describe(self) -> dict:
        return {"solver": self.method, "rtol": float(self.rtol), "atol": float(self.atol),
                "dt_s": float(self.dt)}

    def halved(self) -> Adaptive:
        """Tolerances 100 times tighter, same samples (the convergence checks)."""
        return Adaptive(float(self.rtol) / 100, float(self.atol) / 100, dt=float(self.dt),
                        method=self.method, max_steps=self.max_steps)


Solver = RK4 | Adaptive


def as_solver(solver, *, field: str = "solver") -> Solver:
    """``solver`` if it is a solver object; anything else is refused with what to pass."""
    if isinstance(solver, RK4 | Adaptive):
        return solver
    raise ValueError(f"{field}: expected a solver object, jaxbrach.RK4(dt) or "
                     f"jaxbrach.Adaptive(rtol, atol), got {solver!r}")


def solver_from_table(t, *, default_dt: float = DEFAULT_DT) -> Solver:
    """A ``[solver]`` config table (``jaxbrach._toml.Table``) as a solver object::

        [solver]
        method = "rk4"      # or "dopri8" | "tsit5" | "dopri5" (error-controlled)
        dt_s = 0.00125      # RK4: the step; adaptive: the sample spacing
        rtol = 1e-9         # adaptive only
        atol = 1e-9         # adaptive only (default: rtol)
    """
    t.check_keys({"method", "dt_s", "rtol", "atol", "max_steps"})
    method = t.string("method", "rk4", choices={"rk4", *ADAPTIVE_METHODS})
    dt = t.number("dt_s", default_dt, positive=True, hi=0.05, unit="s")
    if method == "rk4":
        for key in ("rtol", "atol", "max_steps"):
            if key in t:
                raise t.error(key, f"nothing for method = \"rk4\" (a fixed step; {key} is for "
                              "the adaptive methods)", t.data[key])
        return RK4(dt)
    rtol = t.number("rtol", 1e-9, positive=True, hi=1e-2)
    atol = t.number("atol", rtol, positive=True, hi=1e-2)
    max_steps = t.integer("max_steps", 1_000_000, lo=1)
    return Adaptive(rtol, atol, dt=dt, method=method, max_steps=max_steps)


class Step:
    """The RK4 step of a config and where it was given (:func:`step_from_table`): ``source`` a
    file or ``"command line"``, ``field`` e.g. ``"solver.dt_s"``, ``"experiment.dt_s"`` or
    ``"--dt"`` (``""``: inherited, e.g. from the experiment the config starts from)."""

    __slots__ = ("dt", "source", "field")

    def __init__(self, dt: float, source: str, field: str = ""):
        self.dt, self.source, self.field = float(dt), source, field

    @property
    def given(self) -> bool:
        return bool(self.field)

    @property
    def solver(self) -> RK4:
        return RK4(self.dt)

    def error(self, expected: str):
        """A :class:`~jaxbrach.ConfigError` on the step, named where it was given."""
        from .._errors import ConfigError

        return ConfigError(self.source, self.field or "dt_s", expected, self.dt)

    def __repr__(self) -> str:
        return f"Step({self.dt!r}, {self.source!r}, {self.field!r})"


def step_from_table(top, short=None, *, default_dt: float, why: str, override: float | None = None,
             short_hi: float = 0.1) -> Step:
    """The RK4 step of a config (``top``: its whole ``Table``) that takes it in a
    ``[solver]`` table (:func:`solver_from_table`, method ``"rk4"`` only: ``why`` says why
    an adaptive method is refused) or, the short form, as ``dt_s`` of the table ``short``
    (e.g. ``[experiment]``); both given is refused naming both. Neither: ``default_dt``
    (inherited). ``override`` (a checked ``--dt``) replaces it, after the config's own
    step is validated."""
    has_short = short is not None and "dt_s" in short
    if "solver" in top:
        st = top.table("solver")
        if has_short:
            raise short.error("dt_s", f"the step given once: [solver] dt_s or "
                              f"{short.path('dt_s')}, not both (a [solver] table is given)",
                              short.data["dt_s"])
        s = solver_from_table(st, default_dt=default_dt)
        if not isinstance(s, RK4):
            raise st.error("method", f'"rk4" ({why})', s.method)
        step = Step(s.dt, top.source, st.path("dt_s") if "dt_s" in st else "")
    elif has_short:
        step = Step(short.number("dt_s", positive=True, hi=short_hi, unit="s"), top.source,
                    short.path("dt_s"))
    else:
        step = Step(default_dt, top.source)
    if override is not None:
        return Step(_positive("--dt", override, "a positive step in s"), "command line", "--dt")
    return step
