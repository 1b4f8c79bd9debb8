"""Batched work split over several devices (``backend.shard_batch``) gives the results
of one device, and the CLI's start-up settings (host devices, compilation cache).

The multi-device checks run in a subprocess with 2 forced host devices (the device count
is fixed when JAX starts, and this process has started it with one)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import jaxbrach as jb
from jaxbrach.backend import shard_batch
from jaxbrach.search._objectives import _fast_costs, make_evaluator, rollout
from jaxbrach.search._problem import load_problem

assert len(jax.devices()) == 2, jax.devices()
out = {}
# rollouts: a batch of 5 start poses over 2 devices (padded to 6, padding dropped)
m = jb.load_model("three_link")
q0 = np.random.default_rng(1).uniform(-0.5, 0.5, (5, 3))
sim = jax.vmap(lambda q: jb.simulate(m, q, n_steps=40).q)
out["rollout_2"] = np.asarray(shard_batch(sim)(q0)).tolist()
out["rollout_1"] = np.asarray(shard_batch(sim, n_devices=1)(q0)).tolist()
out["rollout_sharding"] = str(shard_batch(sim)(q0[:4]).sharding)
# a greedy decision's candidates: the evaluator of the search on 2 devices and on 1
p = load_problem(sys.argv[1], "phc")
st = p.stages[0]
x = np.random.default_rng(2).normal(0, 1.0, p.shape)
col = p.stage(st.name).columns[1] - 1
c = np.repeat(x[None], 6, 0)
c[:, :, col] += np.linspace(-2, 2, 6)[:, None]
out["eval_2"] = np.asarray(make_evaluator(p, st)(c, col)).tolist()
base = jax.jit(lambda q: rollout(p, q, st.i_stop))(np.where(np.arange(p.n_points) == col, 0, x))
one = shard_batch(_fast_costs(p, st), (None,) * 5 + (0,), n_devices=1)
out["eval_1"] = np.asarray(one(base.q, base.qd, base.failed_at, base.work,
                               np.int32(min(p.support_start_step(col), st.i_stop)), c)).tolist()
print(json.dumps(out))
"""


def _on_two_devices(code: str, timeout: float) -> dict:
    """Run ``code`` with the 3-link search config as its argument in a subprocess with 2
    forced host devices; the JSON it prints last."""
    env = {**os.environ, "PYTHONPATH": str(ROOT),
           "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    r = subprocess.run([sys.executable, "-c", code, str(ROOT / "configs" / "search" /
                                                        "three_link.toml")],
                       capture_output=True, text=True, env=env, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # 106 s at load 4 (four evaluator/rollout compilations in a subprocess)
def test_two_host_devices_give_one_device_results():
    out = _on_two_devices(_CHILD, 600)
    a, b = np.asarray(out["rollout_2"]), np.asarray(out["rollout_1"])
    assert a.shape == (5, 41, 3)
    np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15)
    assert "batch" in out["rollout_sharding"]  # really split over the mesh axis
    e2, e1 = np.asarray(out["eval_2"]), np.asarray(out["eval_1"])
    assert e2.shape == (6,) and np.all(np.isfinite(e1)) and np.ptp(e1) > 0
    np.testing.assert_allclose(e2, e1, rtol=1e-15, atol=0)


_GRAD_CHILD = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import jaxbrach.backend._devices as devices
from jaxbrach.search._batch import gradient_runs
from jaxbrach.search._problem import load_problem

assert len(jax.devices()) == 2, jax.devices()
p = load_problem(sys.argv[1], "phc")
lim = np.asarray([float(p.model.torque_limit[j]) for j in p.joints])[:, None]
rng = np.random.default_rng(1)
jobs = {"zeros": (p, "lbfgsb", p.initial_points())}
for k in range(2):  # three runs: the batch of 3 is padded to 4 over the 2 devices
    jobs[f"random{k}"] = (p, "lbfgsb", np.clip(rng.normal(0, 1, p.shape), -lim, lim))
out = {"two": {}, "one": {}}
for name in ("two", "one"):
    if name == "one":
        devices.device_count = lambda: 1  # shard_batch reads it at call time
    res = gradient_runs(jobs, max_steps=2)
    out[name] = {lab: {"points": np.asarray(r.points).tolist(),
                       "costs": [s.cost for s in r.stages],
                       "evals": [s.rollouts for s in r.stages]} for lab, r in res.items()}
print(json.dumps(out))
"""


@pytest.mark.slow  # two 3-link LBFGSB batch compilations in a subprocess
def test_lbfgsb_batch_split_over_two_devices_gives_one_device_results():
    """compare's LBFGSB batch (``_batch.gradient_runs``) split over 2 host devices ends
    where the same batch on one device ends, to rounding, with the same evaluation counts."""
    out = _on_two_devices(_GRAD_CHILD, 1200)
    assert set(out["two"]) == set(out["one"]) == {"zeros", "random0", "random1"}
    for lab, two in out["two"].items():
        one = out["one"][lab]
        np.testing.assert_allclose(two["points"], one["points"], rtol=1e-7, atol=1e-7)
        np.testing.assert_allclose(two["costs"], one["costs"], rtol=1e-9)
        assert two["evals"] == one["evals"] and two["evals"][0] > 1
    assert np.ptp([out["one"][lab]["costs"][-1] for lab in out["one"]]) > 0  # distinct runs


def test_shard_batch_checks_its_arguments():
    from jaxbrach.backend import padded_size, shard_batch

    assert padded_size(5, 2) == 6 and padded_size(6, 2) == 6 and padded_size(1, 4) == 4
    f = shard_batch(lambda a, b: a + b, (0, None), n_devices=2)
    with pytest.raises(ValueError, match="in_axes"):
        f(np.ones(3))
    g = shard_batch(lambda a, b: a + b, (0, 0), n_devices=2)
    with pytest.raises(ValueError, match="one leading size"):
        g(np.ones(3), np.ones(4))


def test_shard_batch_compiles_with_its_compiler_options():
    """``compiler_options`` reach XLA on the one-device and the split path (an option XLA
    does not know is an error there), and ``gradient_options`` are valid ones."""
    import jax

    from jaxbrach.backend import gradient_options, shard_batch

    x = np.arange(4.0)
    for n in (1, 2):
        bad = shard_batch(jax.vmap(lambda a: 2 * a), n_devices=n,
                          compiler_options={"xla_not_an_option": True})
        with pytest.raises(Exception, match="xla_not_an_option"):
            bad(x)
    opts = gradient_options()
    assert opts == ({"xla_cpu_use_fusion_emitters": False}
                    if jax.default_backend() == "cpu" else {})
    good = shard_batch(jax.vmap(lambda a: 2 * a), compiler_options=opts)
    np.testing.assert_array_equal(good(x), 2 * x)


def test_startup_settings(tmp_path, monkeypatch):
    """--devices and the cache directory: what the CLI sets before JAX starts."""
    from jaxbrach._errors import ConfigError
    from jaxbrach._startup import CACHE_ENV, parse_devices, resolve_cache

    assert parse_devices("3", "command line", "--devices") == 3
    with pytest.raises(ConfigError, match="--devices: expected a whole number"):
        parse_devices("0", "command line", "--devices")
    monkeypatch.setenv(CACHE_ENV, "off")
    assert resolve_cache(False) is None
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    assert resolve_cache(False) == tmp_path / "c"
    assert resolve_cache(True) is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert resolve_cache(False) == tmp_path / "jaxbrach" / "jax"


def test_cli_sets_devices_and_cache_before_jax_starts(tmp_path):
    """A fresh process: ``jaxbrach --devices 2`` gives two CPU devices and compiled
    programs land in the cache directory; ``--devices 1 --no-cache`` one device, no files."""
    code = ("import sys, jax\n"
            "from jaxbrach.cli import main\n"
            "rc = main(sys.argv[1:-1] + ['export-mjcf', 'three_link', '--out', sys.argv[-1]])\n"
            "jax.jit(lambda x: x * 3.0 + 1.0)(jax.numpy.ones(7))\n"
            "print(rc, len(jax.devices()))\n")
    for n, flags in ((2, []), (1, ["--no-cache"])):
        cache = tmp_path / f"cache{n}"
        env = {**os.environ, "PYTHONPATH": str(ROOT), "JAXBRACH_CACHE": str(cache)}
        env.pop("XLA_FLAGS", None)
        r = subprocess.run([sys.executable, "-c", code, "--devices", str(n), *flags,
                            str(tmp_path / f"m{n}.xml")],
                           capture_output=True, text=True, env=env, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        assert r.stdout.split()[-2:] == ["0", str(n)]
        files = [f for f in cache.rglob("*") if f.is_file()] if cache.exists() else []
        assert bool(files) == (not flags), files


@pytest.mark.slow  # moved out of the default suite (< 3 min): ~16 s
def test_rematerialised_steps_give_the_same_gradient():
    """``simulate(remat=True)`` (each RK4 step recomputed on the way back) differentiates
    to the gradient of the stored-steps rollout, w.r.t. the start and the model."""
    import jax
    import jax.numpy as jnp

    import jaxbrach as jb

    m = jb.load_model("three_link")
    q0 = jnp.asarray([0.3, -0.4, 0.2])

    def loss(q, mass, remat):
        mm = m.replace(mass=mass)
        tr = jb.simulate(mm, q, n_steps=60, solver=jb.RK4(0.005), remat=remat)
        return jnp.sum(tr.q[-1] ** 2) + jnp.sum(jb.energy(mm, tr.q[30], tr.qd[30])[0])

    g0 = jax.jit(jax.value_and_grad(lambda q, w: loss(q, w, False), argnums=(0, 1)))(q0, m.mass)
    g1 = jax.jit(jax.value_and_grad(lambda q, w: loss(q, w, True), argnums=(0, 1)))(q0, m.mass)
    for a, b in zip(jax.tree.leaves(g0), jax.tree.leaves(g1), strict=True):
        assert np.all(np.isfinite(a)) and np.any(a != 0)
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)
