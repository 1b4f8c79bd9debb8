"""The Table 8.1 reports: integrative (thesis Chapter 7, §8.5), tailored (§8.2) and
interactive control (§8.4), each beside the thesis's rows.

Each ``*_report`` returns ``{file name: text}`` for the command to write; the runs
themselves write their run directories as their commands do.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from .._configs import shipped_dir
from ..experiments import TABLE_81, TABLE_HEAD, TABLE_NOTE, table_cells
from ..io import Column, Table

# --- integrative control (thesis Table 7.1's recipes, Table 8.1's rows) ---

#: thesis Table 8.1 (E_k in J, E_p = COM height in m), the rows the recipes correspond to
TABLE81_INTEGRATE = {
    "3-Link Tail+Inter": (51.2, -0.78),
    "3-Link Heur+Inter": (28.0, -0.76),
    "9-Link Tail+Inter": (30.2, -0.49),
    "9-Link Heur+Inter": (35.0, -0.46),
    "9-Link Heur+Tail": (33.3, -0.52),
    "9-Link Interactive Over-Head": (27.2, -0.40),
}
#: (model, recipe code) -> its Table 8.1 row
MATCH = {
    ("three_link", "ITSC"): "3-Link Tail+Inter",
    ("three_link", "HIPP"): "3-Link Heur+Inter",
    ("nine_link", "TISC"): "9-Link Tail+Inter",
    ("nine_link", "HIPP"): "9-Link Heur+Inter",
    ("nine_link", "HTSC"): "9-Link Heur+Tail",
    ("nine_link", "overhead"): "9-Link Interactive Over-Head",
}


def _model_of(name: str) -> str:
    return "nine_link" if name.startswith("nine_link") else (
        "three_link" if name.startswith("three_link") else "?")


def integrate_recipes() -> list[Path]:
    """The shipped recipes (``configs/integrate/``), the slowest (9-link) first."""
    cfgs = sorted(shipped_dir("integrate").glob("*.toml"))
    cfgs.sort(key=lambda p: (not p.stem.startswith("nine_link"), p.stem))
    return cfgs


def run_integrate_recipe(cfg: Path, out: Path) -> tuple[str, int, float]:
    """``jaxbrach integrate <cfg> --out <out>/<name>`` in a subprocess (its output in
    ``<out>/<name>.log``, kept if it fails); the trajectories (``*.npz``) are deleted.
    Returns (name, exit status, wall time in s)."""
    run = out / cfg.stem
    t0 = time.perf_counter()
    log = out / f"{cfg.stem}.log"
    with open(log, "w") as fh:
        rc = subprocess.call([sys.executable, "-m", "jaxbrach", "integrate", str(cfg),
                              "--out", str(run)], stdout=fh, stderr=subprocess.STDOUT)
    for f in run.rglob("*.npz"):
        f.unlink()
    if rc == 0:
        log.unlink()
    return cfg.stem, rc, time.perf_counter() - t0


def _integrate_grasped(r: dict) -> str:
    g = r["grasped"]
    if g:
        return "yes" + (f" ({r['grasp_time_s']:.3f} s)" if r["grasp_time_s"] else "")
    return "no" if g is not None else r["status"]


INTEGRATE_COLUMNS = [
    Column("recipe"), Column("model"), Column("code"),
    Column("peak_kinetic_J", "peak E_k (J)", ".1f", right=True),
    Column("com_upswing_max_m", "COM after lowest (m)", ".2f", right=True),
    Column("closest_approach_m", "closest (m)", ".4f", right=True),
    Column("grasped", cell=_integrate_grasped),
    Column("grasp_time_s", md=False), Column("wall_time_s", md=False),
    Column("table81_row", "Table 8.1 row", cell=lambda r: r["table81_row"] or "—"),
    Column("table81_Ek_J", "thesis E_k (J)", ".1f", right=True),
    Column("table81_Ep_m", "thesis E_p (m)", ".2f", right=True),
    Column("status", md=False),
    Column("integration_error", TABLE_HEAD[0]), Column("half_step", TABLE_HEAD[1]),
]


def integrate_report(out: Path, names: list[str], failed: dict[str, int]) -> dict[str, str]:
    """``table.md`` and ``table.csv`` from the run summaries ``<out>/<name>/summary.json``
    (a missing one is a failed run; ``failed``: name -> exit status)."""
    rows = []
    for name in names:
        sp = Path(out) / name / "summary.json"
        s = json.loads(sp.read_text()) if sp.exists() else {}
        code = s.get("recipe", {}).get("code", "?")
        model = _model_of(name)
        key = "overhead" if name.endswith("overhead") else code
        ref = MATCH.get((model, key))
        ek, ep = TABLE81_INTEGRATE.get(ref, (None, None))
        rows.append({
            "recipe": name, "model": model, "code": code,
            "peak_kinetic_J": s.get("peak_kinetic_J"),
            "com_upswing_max_m": s.get("com_upswing_max_m"),
            "closest_approach_m": s.get("closest_approach_m"),
            "grasped": s.get("grasped") if s else None,
            "grasp_time_s": s.get("grasp_time_s"),
            "wall_time_s": s.get("wall_time_s"),
            "table81_row": ref or "", "table81_Ek_J": ek, "table81_Ep_m": ep,
            "status": "ok" if s else f"failed (rc={failed.get(name, '?')})",
            **dict(zip(("integration_error", "half_step"), table_cells(s), strict=True)),
        })
    table = Table(INTEGRATE_COLUMNS, rows)
    ok = [r for r in rows if r["grasped"]]
    miss = [r["recipe"] for r in rows if r["grasped"] is False]
    bad = [r["recipe"] for r in rows if r["grasped"] is None]
    note = (
        "The numbers are not expected to match the thesis: its models (segment masses, "
        "lengths, joint limits), integrator, torque limits and control points or gains are "
        "not fully given and were calibrated here, and the recipes' controllers (tailored "
        "PD gains, search weights and budgets, the animator's edits) are this package's own, "
        "so only the qualitative outcome is comparable — whether the recipe brachiates to "
        f"the next bar. Here {len(ok)} of {len(rows)} recipes grasp"
        + (f"; {', '.join(miss)} do not" if miss else "")
        + (f"; {', '.join(bad)} did not run" if bad else "") + ". "
        "The 9-link Interactive Over-Head row has no recipe: the recipe schema refuses "
        "pure interactive control (IISC, Table 7.1 \"Nothing integrated\"); it is made "
        "with `jaxbrach edit` instead.")
    lines = [
        "# Integrative-control recipes beside thesis Table 8.1", "",
        "Generated by `jaxbrach report integrate`", "",
        "Every recipe of `configs/integrate/` in full mode (run directories beside this "
        "file, trajectories dropped). Peak E_k = peak kinetic energy (J); COM = highest "
        "centre-of-mass height after the lowest point (m, the thesis's E_p); closest = "
        "closest palm–bar approach (m, grasp radius 0.04 m).",
        "", TABLE_NOTE, "", *table.markdown_lines(), "", note, ""]
    return {"table.md": "\n".join(lines), "table.csv": table.to_csv()}


# --- tailored control (thesis §8.2) ---

#: the scenes the tailored experiments are also run on: the target bar moved
TAILORED_PERTURB = ["target_x=-0.1,-0.05,0.05,0.1", "target_y=0.05"]
#: (experiment, thesis row of Table 8.1)
TAILORED_ROWS = [("free_swing_three_link", "3-Link FreeSwing"),
                 ("tailored_three_link", "3-Link Tailored"),
                 ("free_swing_nine_link", "9-Link FreeSwing"),
                 ("tailored_nine_link", "9-Link Tailored Normal"),
                 ("tailored_nine_link_hold_arm", "9-Link Tailored Hold-Arm-Control")]

TAILORED_COLUMNS = [
    Column("experiment"), Column("row", "thesis row"),
    Column("peak_kinetic_J", "peak E_k [J]", ".1f"), Column("ek", "thesis E_k [J]", ".1f"),
    Column("com_upswing_max_m", "highest COM after the lowest point [m]", ".3f"),
    Column("ep", "thesis E_p [m]", ".2f"),
    Column("closest_approach_m", "closest approach [m]", ".4f"),
    Column("grasp_time_s", "grasped at [s]",
           cell=lambda s: f"{s['grasp_time_s']:.3f}" if s["grasped"] else "no"),
    Column("trunk_at_closest_deg", "trunk from vertical at grasp [deg]",
           cell=lambda s: f"{s['trunk_at_closest_deg']:.1f}" if s["grasped"] else "-"),
    Column("dt_s", "dt [s]"),
    Column("integration_error", TABLE_HEAD[0]), Column("half_step", TABLE_HEAD[1]),
]


def tailored_runs(out: Path, say=print) -> dict[str, dict]:
    """Run the free swings and the tailored experiments of :data:`TAILORED_ROWS` into
    ``<out>/<experiment>/``; their summaries by experiment."""
    from ..experiments import load_experiment, peek_dtype, set_precision
    from ..runs import run_experiment

    exp = shipped_dir("experiments")
    set_precision(peek_dtype(exp / f"{TAILORED_ROWS[0][0]}.toml"))
    res = {}
    for name, _ in TAILORED_ROWS:
        res[name] = run_experiment(load_experiment(exp / f"{name}.toml"), Path(out) / name)
        say(f"{name}: closest {res[name]['closest_approach_m']:.4f} m, grasped "
            f"{res[name]['grasped']}")
    return res


def tailored_experiments() -> list[str]:
    """The tailored experiments of :data:`TAILORED_ROWS` (also run on moved target bars)."""
    return [name for name, _ in TAILORED_ROWS if name.startswith("tailored")]


def tailored_report(res: dict[str, dict], scenes: dict[str, dict]) -> dict[str, str]:
    """``table.md`` and ``table.csv``: the runs of :func:`tailored_runs` beside Table 8.1,
    the thesis's claims about them checked (§8.2: tailored control pumps energy; hold-arm
    control, §4.3.2, pulls the COM up before release and reaches higher), and each
    tailored experiment on the moved-target scenes (``scenes``: experiment -> the
    ``jaxbrach robustness`` result of :data:`TAILORED_PERTURB`)."""
    import numpy as np

    from ..experiments import energy_series, experiment_trajectory, load_experiment

    exp = shipped_dir("experiments")
    rows = []
    for name, row in TAILORED_ROWS:
        s = res[name]
        ek, ep = TABLE_81[row][:2]
        rows.append({**s, "experiment": name, "row": row, "ek": ek, "ep": ep,
                     **dict(zip(("integration_error", "half_step"), table_cells(s),
                                strict=True))})
    table = Table(TAILORED_COLUMNS, rows, csv="text")

    def hi(n):
        return res[n]["com_upswing_max_m"]

    def ke(n):
        return res[n]["peak_kinetic_J"]

    hcfg = load_experiment(exp / "tailored_nine_link_hold_arm.toml")
    htr = experiment_trajectory(hcfg)
    y = np.asarray(energy_series(hcfg.model, htr)["com_height"])
    holding = np.asarray(htr.t) < hcfg.release
    hold_start, hold_max = float(y[0]), float(y[holding].max())

    claims = [
        ("3-link tailored pumps energy (highest COM above the free swing's)",
         hi("tailored_three_link") > hi("free_swing_three_link"),
         f"{hi('tailored_three_link'):.3f} m vs {hi('free_swing_three_link'):.3f} m"),
        ("9-link tailored pumps energy (highest COM above the free swing's)",
         hi("tailored_nine_link") > hi("free_swing_nine_link"),
         f"{hi('tailored_nine_link'):.3f} m vs {hi('free_swing_nine_link'):.3f} m"),
        ("9-link hold-arm tailored pumps energy",
         hi("tailored_nine_link_hold_arm") > hi("free_swing_nine_link"),
         f"{hi('tailored_nine_link_hold_arm'):.3f} m vs {hi('free_swing_nine_link'):.3f} m"),
        ("hold-arm control is more powerful: higher peak E_k than normal tailored control",
         ke("tailored_nine_link_hold_arm") > ke("tailored_nine_link"),
         f"{ke('tailored_nine_link_hold_arm'):.1f} J vs {ke('tailored_nine_link'):.1f} J"),
        ("HLD pulls the COM up while both hands hold (thesis Fig. 8.10: -0.45 -> -0.41 m)",
         hold_max > hold_start,
         f"highest COM before release {hold_max:.3f} m vs {hold_start:.3f} m at the start"),
        ("hold-arm control reaches a higher COM than normal tailored control (after the "
         "lowest point, up to the grasp)",
         hi("tailored_nine_link_hold_arm") > hi("tailored_nine_link"),
         f"{hi('tailored_nine_link_hold_arm'):.3f} m vs {hi('tailored_nine_link'):.3f} m"),
    ] + [(f"{name} grasps", bool(res[name]["grasped"]),
          f"closest approach {res[name]['closest_approach_m']:.4f} m")
         for name, _ in TAILORED_ROWS if name.startswith("tailored")]
    claim_table = Table([Column("claim"), Column("holds", cell=lambda r: "yes" if r["holds"]
                                                 else "**no**"), Column("numbers")],
                        [{"claim": c, "holds": ok, "numbers": n} for c, ok, n in claims])

    md = ["# Tailored control beside thesis Table 8.1", "",
          "Generated by `jaxbrach report tailored` from the committed configs "
          "(configs/experiments/, configs/controllers/); run directories (summary.json, "
          "energy/distance plot, strobe, resolved config) are beside this file.", "",
          "E_p in Table 8.1 is the centre of mass height in metres relative to the bar "
          "(see results/calibration.md); here it is the highest COM after the lowest point, "
          "up to the grasp. Our models are fitted to the thesis's free swing only, and the "
          "controllers' gains are tuned by `jaxbrach tune tailored` for a grasp with the "
          "trunk near vertical, so the tailored numbers are not expected to equal the "
          "thesis's; its claims are checked below.", "", TABLE_NOTE, "",
          *table.markdown_lines(),
          "", "## The thesis's claims", "", *claim_table.markdown_lines()]
    if not hi("tailored_nine_link_hold_arm") > hi("tailored_nine_link"):
        md += ["", "**Why the last COM claim can fail here.** The grasp ends the swing, so "
               "the highest COM counted is the one up to the grasp. When the hold-arm run's "
               "palm reaches the bar while the body is still rising (its COM keeps climbing "
               "after the grasp time, see its energy plot), its counted height is lower than "
               "a run that grasps at the top of its swing, even with more energy in the "
               "swing (the peak E_k row). The thesis's own evidence for hold-arm control is "
               "the pull-up before release and the stronger swing, the two rows above it."]
    md += _scenes_section(scenes)
    md.append("")
    return {"table.md": "\n".join(md), "table.csv": table.to_csv()}


def _dash(r: dict, key: str, spec: str) -> str:
    return format(r[key], spec) if r["grasped"] else "-"


SCENE_COLUMNS = [
    Column("experiment"), Column("scene"),
    Column("grasped", cell=lambda r: "yes" if r["grasped"] else "**no**"),
    Column("first_pass", "first pass", cell=lambda r: (
        "yes" if r["first_pass"] else "**no**") if r["grasped"] else "-"),
    Column("grasp_time_s", "grasp time [s]", cell=lambda r: _dash(r, "grasp_time_s", ".3f")),
    Column("closest_m", "closest approach [m]", ".4f"),
    Column("trunk_deg", "trunk from vertical at grasp [deg]",
           cell=lambda r: _dash(r, "trunk_deg", "+.1f")),
]


def tailored_scene_lines(name: str, res: dict) -> str:
    """One line on how ``name`` fared on the moved-target scenes (``res``: its
    ``jaxbrach robustness`` result)."""
    cells = res["cells"]["tailored"]
    labels = res["scenes"]
    n_ok = sum(cells[lab]["grasped"] and cells[lab]["first_pass"] for lab in labels)
    worst = max(abs(cells[lab]["trunk_deg"]) for lab in labels if cells[lab]["grasped"]) \
        if any(cells[lab]["grasped"] for lab in labels) else float("nan")
    return (f"{name}: grasps on the first pass on {n_ok} of {len(labels)} scenes, trunk "
            f"within {worst:.1f} deg of the vertical at its grasps")


def _scenes_section(scenes: dict[str, dict]) -> list[str]:
    """Every tailored experiment on the moved-target scenes (``jaxbrach robustness``)."""
    md = ["", "## On moved target bars", "",
          "Each tailored experiment unchanged on the nominal scene and with the target bar "
          "moved (`jaxbrach robustness configs/experiments/<experiment>.toml --perturb "
          + " ".join(TAILORED_PERTURB) + "`, run directories in `scenes/`). First pass: the "
          "grasp comes before the swing first turns back (the COM's horizontal velocity "
          "negative after it was positive). Closest approach: over the whole rollout (grasp "
          "radius 0.04 m).", ""]
    rows = [{**res["cells"]["tailored"][lab], "experiment": name, "scene": lab}
            for name, res in scenes.items() for lab in res["scenes"]]
    return md + Table(SCENE_COLUMNS, rows).markdown_lines() + [""] + [
        f"- {tailored_scene_lines(name, res)}" for name, res in scenes.items()]


# --- interactive control (thesis §8.4) ---

def interactive_configs() -> list[str]:
    """The names of the shipped interactive-control configs (``configs/interactive/``)."""
    return sorted(p.stem for p in shipped_dir("interactive").glob("*.toml"))


def run_interactive_config(name: str, out: Path) -> dict:
    """``jaxbrach interactive <name> --out <out>/<name>`` in this process, without its
    ``trajectory.npz``; its summary."""
    from ..edit import load_interactive
    from ..experiments import set_precision
    from ..runs import run_interactive

    set_precision("float64")
    run = Path(out) / name
    s = run_interactive(load_interactive(shipped_dir("interactive") / f"{name}.toml"), run)
    (run / "trajectory.npz").unlink(missing_ok=True)
    return s


def _over_head(r: dict) -> str:
    return f"{'yes' if r['over_head'] else 'no'} ({r['palm_above_shoulder_min_m']:+.3f} m)"


def _grasp_at(r: dict) -> str:
    return f"yes ({r['grasp_time_s']:.3f} s)" if r["grasped"] else "no"


INTERACTIVE_COLUMNS = [
    Column("run"), Column("model"), Column("edits", right=True),
    Column("peak_kinetic_J", "peak E_k (J)", ".1f", right=True),
    Column("com_upswing_max_m", "COM after lowest (m)", ".3f", right=True),
    Column("closest_approach_m", "closest (m)", ".4f", right=True),
    Column("grasped", cell=_grasp_at), Column("grasp_time_s", md=False),
    Column("over_head", "arm over the head (palm above shoulder, min)", cell=_over_head),
    Column("palm_above_shoulder_min_m", md=False),
    Column("fastest_joint", "fastest joint"), Column("beyond_range_deg", "beyond range (deg)"),
    Column("table81", "Table 8.1 row"),
    Column("thesis_E_k_J", "thesis E_k (J)", ".1f", missing="", right=True),
    Column("thesis_E_p_m", "thesis E_p (m)", ".2f", missing="", right=True),
    Column("integration_error", TABLE_HEAD[0]), Column("half_step", TABLE_HEAD[1]),
]
STAGE_COLUMNS = [
    Column("run"), Column("stage", right=True), Column("note"),
    Column("after_ops", "ops", right=True),
    Column("peak_kinetic_J", "peak E_k (J)", ".1f", right=True),
    Column("com_upswing_max_m", "COM after lowest (m)", ".3f", right=True),
    Column("closest_approach_m", "closest (m)", ".4f", right=True),
    Column("grasped", cell=_grasp_at),
]


def _interactive_row(name: str, s: dict) -> dict:
    ek, ep = TABLE_81.get(s.get("table81", ""), (None, None, None))[:2]
    return {"run": name, "model": s["model"], "edits": s["edits"]["raise_lower"],
            "peak_kinetic_J": s["peak_kinetic_J"], "com_upswing_max_m": s["com_upswing_max_m"],
            "closest_approach_m": s["closest_approach_m"], "grasped": s["grasped"],
            "grasp_time_s": s["grasp_time_s"], "over_head": s["over_head"],
            "palm_above_shoulder_min_m": s["palm_above_shoulder_min_m"],
            "fastest_joint": f"{s['fastest_joint']['joint']} "
                             f"{s['fastest_joint']['rad_s']:.1f} rad/s",
            "beyond_range_deg": "; ".join(f"{k} {v:.1f}" for k, v in
                                          s["beyond_range_deg"].items()) or "none",
            "table81": s.get("table81", ""), "thesis_E_k_J": ek, "thesis_E_p_m": ep,
            **dict(zip(("integration_error", "half_step"), table_cells(s), strict=True))}


def interactive_report(out: Path, names: list[str]) -> dict[str, str]:
    """``table.md`` (one row per run, then one per stage of each log: the points after
    every backup) and ``table.csv`` from the summaries ``<out>/<name>/summary.json``."""
    rows, stages = [], []
    for name in names:
        s = json.loads((Path(out) / name / "summary.json").read_text())
        rows.append(_interactive_row(name, s))
        stages += [{**st, "run": name} for st in s["stages"]]
    table = Table(INTERACTIVE_COLUMNS, rows)
    lines = [
        "# Interactive control on its own beside thesis Table 8.1 (§8.4)", "",
        "Generated by `jaxbrach report interactive` from `configs/interactive/*.toml`"
        " (each a zero start control-point file plus an edit log; run directories beside "
        "this file). peak E_k and the highest COM after the lowest point are counted from "
        "the release to the grasp; closest approach is the first sample within the 0.04 m "
        "grasp radius when there is a grasp. Edits = raise/lower key presses in the log. The "
        "fastest joint and the excursions beyond the model's joint ranges (which the dynamics "
        "report but do not enforce) are also counted from the release to the grasp; the "
        "plots and trajectories stop at the grasp (marked).",
        "", TABLE_NOTE, "",
        "**Who made the edits:** no animator. This machine has no display; every log's key "
        "presses were chosen by a scripted search standing in for one (each config says "
        "which), then written as a staged log through the editor's API by "
        "`jaxbrach stage-edits`.", "",
        *table.markdown_lines(),
        "", "## Stages of each log (the points after every backup, thesis Fig. 8.25)", "",
        *Table(STAGE_COLUMNS, stages).markdown_lines(), ""]
    return {"table.md": "\n".join(lines), "table.csv": table.to_csv()}
