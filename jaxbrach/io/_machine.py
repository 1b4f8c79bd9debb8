"""What a benchmark records: the machine it ran on, the wall and CPU time of what it
timed (and whether the reference got its cores), and, as a baseline, the package's code
as it was at an earlier git revision."""

from __future__ import annotations

import os
import platform
import sys


def machine_info(**extra: str) -> dict:
    """CPU model, core count, platform and library versions (``extra`` adds more)."""
    import jax
    import jaxlib
    import numpy as np

    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": sys.version.split()[0],
            "platform": platform.platform(), "jax": jax.__version__,
            "jaxlib": jaxlib.__version__, "numpy": np.__version__,
            "jax_backend": jax.default_backend(), **extra}


def process_memory_mb(field: str = "VmRSS") -> float | None:
    """This process's resident memory now (``"VmRSS"``) or its high-water mark
    (``"VmHWM"``), in MB (2^20 bytes), from ``/proc/self/status``; None where that is not
    available (not Linux)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def reset_peak_memory() -> bool:
    """Reset the resident high-water mark (``VmHWM``) to the current size (Linux
    ``/proc/self/clear_refs``); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _rusage_cpu(who) -> float:
    import resource

    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


class Timed:
    """Wall and CPU time of a block in this process (all threads) or of a child process
    (its waited-for descendants included), the load average around it and peak memory.

    ``cpu_wall`` is CPU seconds over wall seconds: about ``k`` when ``k`` cores kept busy.
    A timing is a valid reference for a ratio only if it got its cores (:meth:`got`).
    """

    def __init__(self, children: bool = False):
        import resource

        self._who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
        self.wall_s = self.cpu_s = 0.0
        self.peak_mb: float | None = None
        self.largest_mb = 0.0
        self.returncode: int | None = None
        self.stdout = self.stderr = ""
        self.load_start = self.load_end = (0.0, 0.0, 0.0)

    def __enter__(self) -> Timed:
        import time

        self.load_start = os.getloadavg()
        self._c0, self._t0 = _rusage_cpu(self._who), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        import resource
        import time

        self.wall_s = time.perf_counter() - self._t0
        self.cpu_s = _rusage_cpu(self._who) - self._c0
        self.load_end = os.getloadavg()
        # the largest process's peak RSS so far (Linux: ru_maxrss in KB)
        self.largest_mb = resource.getrusage(self._who).ru_maxrss / 1024
        if self.peak_mb is None:
            self.peak_mb = self.largest_mb

    @property
    def cpu_wall(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0

    def got(self, cores: float = 1.0, fraction: float = 0.8) -> bool:
        """Whether it kept at least ``fraction`` of ``cores`` busy (a shared machine gives
        a reference that fell short less than its cores: its ratios are invalid)."""
        return got_cores(self.cpu_wall, cores, fraction)


def got_cores(cpu_wall: float, cores: float = 1.0, fraction: float = 0.8) -> bool:
    """The validity rule: ``cpu_wall >= fraction * cores``."""
    return cpu_wall >= fraction * cores


def timed_call(fn, *args, **kwargs) -> tuple:
    """``(fn(*args, **kwargs), Timed)``, timed in this process."""
    with Timed() as t:
        out = fn(*args, **kwargs)
    return out, t


def time_child(cmd: list[str], *, cwd=None, env=None, sample_memory: bool = False,
               capture: bool = True, check: bool = False) -> Timed:
    """Run ``cmd`` to its end and time it (:class:`Timed` with ``returncode``, ``stdout``,
    ``stderr``). ``peak_mb`` is ``largest_mb``, the largest process's peak RSS so far; with
    ``sample_memory`` (Linux) the peak of the summed RSS of the child and all its
    descendants, sampled every 0.2 s. ``check``: raise ``RuntimeError`` on a non-zero exit
    (with the end of its stderr)."""
    import subprocess
    import time

    out = subprocess.PIPE if capture else subprocess.DEVNULL
    with Timed(children=True) as t:
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out, stderr=out, text=True)
        if sample_memory:
            peak = 0.0
            while p.poll() is None:
                peak = max(peak, sum(_rss_mb(q) for q in _process_tree(p.pid)))
                time.sleep(0.2)
            t.peak_mb = peak
        t.stdout, t.stderr = p.communicate()
        t.stdout, t.stderr = t.stdout or "", t.stderr or ""
    t.returncode = p.returncode
    if check and p.returncode:
        raise RuntimeError(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n"
                           + t.stderr[-2000:])
    return t


def _process_tree(pid: int) -> list[int]:
    kids: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    kids.setdefault(int(fh.read().rsplit(")", 1)[1].split()[1]), []).append(
                        int(d))
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [pid]
    while todo:
        out.append(todo.pop())
        todo.extend(kids.get(out[-1], []))
    return out


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, IndexError, ValueError):
        return 0.0


def rotated(items, r: int) -> list:
    """``items`` rotated by ``r``: round ``r`` of interleaved timings starts elsewhere."""
    items = list(items)
    k = r % len(items) if items else 0
    return items[k:] + items[:k]


def ratio_text(x: float, valid: bool, fmt: str = ".2f") -> str:
    """A ratio for a table: its value, or ``invalid (value)`` when the reference did not
    get its cores."""
    return format(x, fmt) if valid else f"invalid ({format(x, fmt)})"


def md_table(header: list[str], rows: list, left: int = 1) -> str:
    """A markdown table; the first ``left`` columns left-aligned, the others right."""
    sep = ["---"] * left + ["---:"] * (len(header) - left)
    return "\n".join("| " + " | ".join(map(str, r)) + " |" for r in [header, sep, *rows])


def machine_lines(load_start, load_end, **extra: str) -> list[str]:
    """Markdown bullet lines: the machine (:func:`machine_info`) and its load average
    (1, 5, 15 min) at a benchmark's start and end."""
    m = machine_info(**extra)
    libs = ", ".join(f"{k} {m[k]}" for k in ("jax", "jaxlib", "numpy", *extra))

    def load(x):
        return " ".join(f"{v:.2f}" for v in x)

    return [f"- CPU: {m['cpu']}, {m['cores']} logical cores, backend {m['jax_backend']}",
            f"- {m['platform']}, Python {m['python']}; {libs}",
            f"- load average (1, 5, 15 min) at start {load(load_start)}, at end "
            f"{load(load_end)} (shared machine)"]


def module_at_revision(rev: str, module: str, repo=None):
    """``(module, note)``: ``jaxbrach.<module>`` as it was at git revision ``rev`` of the
    checkout ``repo`` (default: the one this package is in), imported under the alias
    package ``jaxbrach_<sha>`` (its relative imports resolve inside the old tree), so that
    it runs beside today's code in one process. ``(None, why)`` when the revision is not
    available (no git, not a checkout, or a shallow clone without that history)."""
    import importlib
    import io
    import subprocess
    import sys
    import tarfile
    import tempfile
    from pathlib import Path

    repo = Path(repo) if repo is not None else Path(__file__).resolve().parents[2]

    def git(*a, **kw):
        return subprocess.run(["git", "-C", str(repo), *a], capture_output=True, **kw)

    try:
        r = git("rev-parse", "--verify", "-q", f"{rev}^{{commit}}", text=True)
    except OSError:
        return None, f"revision {rev} not available: git is not installed"
    if r.returncode:
        shallow = git("rev-parse", "--is-shallow-repository", text=True).stdout.strip()
        why = ("this is a shallow clone without that history (git fetch --unshallow)"
               if shallow == "true" else "no such commit in " + str(repo))
        return None, f"revision {rev} not available: {why}"
    sha = r.stdout.strip()
    alias = f"jaxbrach_{sha[:10]}"
    if alias not in sys.modules:
        import atexit
        import shutil

        root = Path(tempfile.mkdtemp(prefix="jaxbrach_rev_"))
        atexit.register(shutil.rmtree, root, True)
        tar = git("archive", sha, "jaxbrach", check=True).stdout
        tarfile.open(fileobj=io.BytesIO(tar)).extractall(root, filter="data")
        (root / "jaxbrach").rename(root / alias)
        sys.path.insert(0, str(root))
    return importlib.import_module(f"{alias}.{module}"), f"jaxbrach at {sha[:10]}"
