"""The package installs like one: every shipped config is found by name through the one
resolver (``jaxbrach._configs``), from the checkout and from an installed copy of the
package, and the wheel carries the configs (pyproject's force-include; the slow test
builds the wheel)."""

import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from jaxbrach import ConfigError
from jaxbrach._configs import (
    INSTALLED,
    KINDS,
    PACKAGE,
    as_file,
    config_file,
    configs_dir,
    display_path,
    recorded_file,
    resolve_config,
    shipped_dir,
    source_root,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def _shipped(kind: str) -> list[Path]:
    return sorted((CONFIGS / kind).glob("*.toml"))


def test_checkout_reads_its_own_configs():
    assert not INSTALLED.exists()  # a wheel's copy never lives in the source tree
    assert source_root() == ROOT
    assert configs_dir() == CONFIGS
    assert sorted(p.name for p in CONFIGS.iterdir() if p.is_dir()) == sorted(KINDS)
    assert all(shipped_dir(k) == CONFIGS / k for k in KINDS)


@pytest.mark.parametrize("kind", KINDS)
def test_every_shipped_config_resolves_by_name(kind):
    files = _shipped(kind)
    assert files
    for f in files:
        assert resolve_config(f.stem, kind, field="<x>", expected="x") == f
        assert config_file(f.stem, kind) == f
        rel = Path("configs") / kind / f.name
        assert display_path(f) == str(rel)
        assert recorded_file(rel) == f
    with pytest.raises(ConfigError) as exc:
        config_file("no_such_config", kind)
    assert exc.value.field == "<file>" and files[0].stem in exc.value.expected


def test_command_resolvers_use_the_shipped_names():
    from jaxbrach.commands._common import experiment_path as _experiment_path
    from jaxbrach.edit._run import interactive_path
    from jaxbrach.integrate._config import recipe_path
    from jaxbrach.ladder._config import ladder_path
    from jaxbrach.model._load import resolve_model_path
    from jaxbrach.search import search_config_path

    for prefix in ("free_swing", "tailored"):  # jaxbrach free-swing / tailored <model>
        for f in sorted((CONFIGS / "experiments").glob(f"{prefix}_*.toml")):
            assert _experiment_path(f.stem.removeprefix(f"{prefix}_"), prefix) == f
    for resolve, kind in ((resolve_model_path, "models"), (search_config_path, "search"),
                          (recipe_path, "integrate"), (ladder_path, "ladders"),
                          (interactive_path, "interactive")):
        for f in _shipped(kind):
            assert resolve(f.stem) == f, (resolve, f)
        with pytest.raises(ConfigError, match=_shipped(kind)[0].stem):
            resolve("no_such_config")


def test_readme_paths_resolve_from_any_directory(tmp_path, monkeypatch):
    """``jaxbrach compare configs/search/nine_link.toml`` run elsewhere reads the shipped
    file; a ``configs/`` of the current directory comes first."""
    monkeypatch.chdir(tmp_path)
    ref = "configs/search/nine_link.toml"
    assert as_file(ref) == CONFIGS / "search" / "nine_link.toml"
    assert as_file("configs/search/none.toml") == Path("configs/search/none.toml")
    (tmp_path / "configs" / "search").mkdir(parents=True)
    (tmp_path / ref).write_text("")
    assert as_file(ref) == Path(ref)


def test_every_load_accepts_shipped_names():
    import jaxbrach as jb
    from jaxbrach.control._tailored_config import load_tailored
    from jaxbrach.edit._run import load_interactive
    from jaxbrach.experiments import load_experiment
    from jaxbrach.integrate import load_recipe
    from jaxbrach.ladder import load_ladder

    assert jb.load_model("three_link").n == 3
    assert load_experiment("free_swing_three_link").name == "free_swing_three_link"
    assert load_tailored("three_link_tailored", jb.load_model("three_link")) is not None
    assert load_recipe("three_link_itsc").name == "three_link_itsc"
    assert load_ladder("three_link_regular").name == "three_link_regular"
    assert load_interactive("three_link").name == "three_link"
    from jaxbrach.search._problem import load_problem

    assert load_problem("three_link", "phc").source.endswith("three_link.toml")


@pytest.mark.parametrize("argv, name", [
    (["free-swing", "three_link"], "free_swing_three_link"),
    (["tailored", "three_link"], "tailored_three_link"),
    (["integrate", "three_link_itsc", "--quick"], "three_link_itsc_quick"),
    (["interactive", "three_link"], "three_link"),
    (["brachiate", "three_link_regular"], "brachiate_three_link_regular"),
])
def test_default_outputs_go_under_the_current_directory(argv, name, tmp_path, monkeypatch):
    """Without ``--out`` a command writes ``results/runs/<name>`` in the current
    directory (stopped here at its output check, before any work)."""
    import jaxbrach.io
    from jaxbrach.cli import main

    seen = []

    def stop(path, field="--out"):
        seen.append(Path(path))
        raise ConfigError(str(path), field, "(stopped by the test)")

    monkeypatch.setattr(jaxbrach.io, "prepare_output_dir", stop)
    monkeypatch.setattr(jaxbrach.io, "check_output_dir", stop)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert seen == [Path("results") / "runs" / name]
    assert list(tmp_path.iterdir()) == []


def _wheel_rules() -> dict:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert data["build-system"]["build-backend"] == "hatchling.build"
    return data["tool"]["hatch"]["build"]["targets"]["wheel"]


def test_pyproject_packs_the_configs_where_the_resolver_looks():
    rules = _wheel_rules()
    assert rules["packages"] == ["jaxbrach"]
    assert rules["force-include"] == {"configs": str(INSTALLED.relative_to(PACKAGE.parent))}


@pytest.mark.slow  # the default suite's 3-minute budget
def test_an_installed_copy_reads_its_own_configs(tmp_path):
    """The package laid out as the wheel installs it (``_shipped_configs`` inside, no
    ``configs/`` beside it), imported from another directory: names, README paths and
    the relative references inside configs resolve in the copy, and a command run there
    reads it and writes nothing into it."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "jaxbrach", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(CONFIGS, site / "jaxbrach" / "_shipped_configs")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "JAXBRACH_CACHE": "off"}
    code = """if True:
        from pathlib import Path
        import jaxbrach._configs as c
        from jaxbrach.ladder._config import ladder_path
        from jaxbrach.model._load import resolve_model_path
        assert c.source_root() is None, c.source_root()
        assert c.configs_dir() == c.INSTALLED, c.configs_dir()
        assert Path(c.__file__).is_relative_to(c.INSTALLED.parent)
        f = resolve_model_path("nine_link")
        assert f == c.INSTALLED / "models" / "nine_link.toml", f
        assert c.display_path(f) == "configs/models/nine_link.toml"
        assert c.as_file("configs/ladders/nine_link_regular.toml") == ladder_path(
            "nine_link_regular")
        assert c.writable_default(c.INSTALLED / "interactive" / "x.json") == Path("x.json")
        print("ok")
    """
    r = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
    # a command that loads an interactive config (its experiment, model, start points and
    # edit log, by relative paths inside the copy) and stops at its output place
    (work / "afile").write_text("")
    before = sorted(p for p in (site / "jaxbrach" / "_shipped_configs").rglob("*"))
    r = subprocess.run([sys.executable, "-m", "jaxbrach", "interactive", "three_link",
                        "--out", "afile/run"], cwd=work, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "afile/run: --out:" in r.stderr, r.stderr[-2000:]
    r = subprocess.run([sys.executable, "-m", "jaxbrach", "brachiate", "nowhere"], cwd=work,
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "nine_link_regular" in r.stderr, r.stderr[-2000:]
    assert sorted(p for p in (site / "jaxbrach" / "_shipped_configs").rglob("*")) == before
    assert sorted(p.name for p in work.iterdir()) == ["afile"]


@pytest.mark.slow
def test_the_wheel_carries_every_config(tmp_path):
    """``pip wheel .`` (hatchling from the pip cache or the index): every file of
    ``configs/`` inside the package, nothing of results/ or tests/."""
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q",
                        "-w", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = tmp_path.glob("jaxbrach-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    want = {"jaxbrach/_shipped_configs/" + p.relative_to(CONFIGS).as_posix()
            for p in CONFIGS.rglob("*") if p.is_file()}
    assert want and want <= names, sorted(want - names)
    assert "jaxbrach/_configs.py" in names
    assert not [n for n in names if n.startswith(("results/", "tests/", "configs/"))]


@pytest.mark.slow  # ~40 s: a free swing, a 3-link greedy search and a 3-link ladder
def test_the_readme_python_examples_run(tmp_path):
    """Every ``python`` block of the README runs as written, from another directory
    (shipped names only), and the search and ladder example prints what it says."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) >= 2
    env = {**os.environ, "JAXBRACH_CACHE": "off"}
    outs = []
    for code in blocks:
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append(r.stdout)
    assert re.fullmatch(r"peak kinetic energy \d+\.\d J at 0\.\d\d s", outs[0].strip()), outs[0]
    lines = outs[1].strip().splitlines()
    assert lines[0].startswith("(2, 12) ['SFD ")
    assert [ln.split()[:2] for ln in lines[1:]] == [["1", "True"], ["2", "True"], ["3", "True"]]
    assert not list(tmp_path.iterdir())  # nothing written where it ran


def test_the_readme_names_only_real_commands():
    """Every ``jaxbrach <command>`` the README shows is a command of the parser, and every
    command of the parser is in the README's table."""
    from jaxbrach.cli import build_parser

    text = (ROOT / "README.md").read_text()
    shown = set(re.findall(r"`jaxbrach ([a-z][a-z-]+)", text))
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert shown <= set(sub.choices), shown - set(sub.choices)
    table = text.split("## Commands", 1)[1].split("\n## ", 1)[0]
    assert set(sub.choices) <= set(re.findall(r"`jaxbrach ([a-z][a-z-]+)", table)), (
        set(sub.choices) - set(re.findall(r"`jaxbrach ([a-z][a-z-]+)", table)))

