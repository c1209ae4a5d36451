"""A run for a person to look at: the fitness plot and one self-contained HTML page.

``fitness.png``: best and median Psi per iteration, and how many stand (matplotlib, Agg,
no display needed). ``report.html``: the iteration table (the paper's Table II, with best
Psi and standing), the plot and the film strip embedded as data URIs, the video as
``<video src="run.mp4">`` beside it (the page says so when there is none), the
interactive 3D view of the glb exports (``view3d``, inlined), how the best moves
against people (the realism measures of result.json's best, and of a staged run's whole
get-up), links to the exports that exist, and the config used. It loads nothing from the network, so it works
offline and from any copy of the run directory.
"""

from __future__ import annotations

import base64
import html
import io
import math
import re
from pathlib import Path

import numpy as np

from skelevo.motion import RunSimulations
from skelevo.realism import HUMAN_FIGURES
from skelevo.record import IterationRecord, RunRecord
from skelevo.results import write_atomic
from skelevo.view3d import view_html

EXPORTS = {"best.bvh": "BVH motion of the best skeleton", "best.glb": "glTF (binary) of the best skeleton"}


def fitness_plot(history: tuple[IterationRecord, ...]) -> bytes:
    """Returns the PNG of best and median Psi (m) per iteration above how many stand."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    iterations = list(range(1, len(history) + 1))  # a staged run's rows follow each other, stage by stage
    fitness = [row.fitness for row in history]
    best = [f.min() for f in fitness]
    median = [float(np.median(f)) for f in fitness]
    standing = [int(row.standing.sum()) for row in history]
    population = len(history[0].members)

    figure = Figure(figsize=(7.0, 4.6), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    psi_axes, stand_axes = figure.subplots(2, 1, sharex=True, height_ratios=[3, 2])
    psi_axes.plot(iterations, np.where(np.isfinite(median), median, np.nan), "o-", color="0.45", label="median Ψ")
    psi_axes.plot(iterations, np.where(np.isfinite(best), best, np.nan), "o-", color="#d81a14", label="best Ψ")
    psi_axes.set_ylabel("Ψ (m)")
    psi_axes.set_ylim(bottom=0)
    psi_axes.legend(loc="upper right", frameon=False)
    psi_axes.grid(alpha=0.3)
    psi_axes.set_title("Fitness per iteration (Ψ = 0: standing)")
    stand_axes.bar(iterations, standing, color="#1f4de9", width=0.7)
    stand_axes.set_ylim(0, population)
    stand_axes.set_ylabel(f"standing (of {population})")
    stand_axes.set_xlabel("iteration")
    stand_axes.grid(axis="y", alpha=0.3)
    stand_axes.xaxis.get_major_locator().set_params(integer=True)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def write_fitness_plot(run_dir: Path) -> Path:
    """Writes fitness.png into a finished run directory; returns its path."""
    path = Path(run_dir) / "fitness.png"
    write_atomic(path, fitness_plot(tuple(row for _, row in _rows(RunRecord.load(run_dir)))))
    return path


def _rows(record: RunRecord) -> list[tuple[str, IterationRecord]]:
    """Returns every iteration of a run with its label: its number, or of a staged run
    the stage's name and its number in that stage, stage after stage."""
    if not record.stages:
        return [(str(row.iteration), row) for row in record.history]
    return [(f"{stage.name} {row.iteration}", row) for stage in record.stages for row in stage.history]


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _numbers(indices: tuple[int, ...]) -> str:
    return ", ".join(str(i + 1) for i in indices) or "–"  # as the paper numbers skeletons, from 1


# The measures the page shows (skelevo.realism), with how it says each.
MEASURES = (
    ("foot_slide_m", "foot slide, each foot", "m"),
    ("steps", "steps", ""),
    ("deepest_overlap_m", "deepest overlap between bones", "m"),
    ("rise_duration_s", "rise duration", "s"),
    ("peak_hip_flexion_deg", "peak hip flexion", "°"),
    ("peak_knee_flexion_deg", "peak knee flexion", "°"),
    ("peak_trunk_flexion_deg", "peak trunk flexion", "°"),
    ("jitter_rad_s2", "jitter", "rad/s²"),
    ("tone_work_J_per_kg", "the joints' work", "J/kg"),
    ("impulse_bw", "help: external impulse", "× body weight × 1 s"),
)
GETUP = (
    ("duration_s", "getup_duration_s", "the whole get-up, every stage", "s"),
    ("still_s", "getup_still_s", "of it at rest between stages", "s"),
)


def realism_html(best: dict) -> str:
    """Returns the table of how result.json's best moves (its ``realism``, and a staged
    run's ``getup``) beside people's figures; a line when the run measured none."""
    measured = best.get("realism")
    if not measured:
        return "<p class=missing>No realism measures in result.json (the best diverged, or an older run).</p>"
    e = html.escape

    def shown(value) -> str:
        if value is None:
            return "never"
        if isinstance(value, list):
            return ", ".join(f"{v:.3g}" for v in value)
        return f"{value:.3g}"

    rows = [(label, shown(measured.get(key)), unit, HUMAN_FIGURES.get(key, "")) for key, label, unit in MEASURES]
    getup = best.get("getup")
    if getup:
        rows += [(label, shown(getup[key]), unit, HUMAN_FIGURES.get(human, "")) for key, human, label, unit in GETUP]
    body = "\n".join(
        f"<tr><td>{e(label)}</td><td>{e(value)} {e(unit)}</td><td>{e(people)}</td></tr>"
        for label, value, unit, people in rows
    )
    scope = "the last stage's rise, and the whole get-up" if getup else "its rise"
    return (
        f'<p>The best skeleton\'s motion ({scope}; docs/method.md, "Realism measures"), beside people.</p>'
        "<table class=realism><thead><tr><th>measure</th><th>the best</th><th>people</th></tr></thead>"
        f"<tbody>\n{body}\n</tbody></table>"
    )


def _psi(value: float) -> str:
    return f"{value:.4f}" if math.isfinite(value) else "∞ (diverged)"


def report_html(run_dir: Path, simulations: RunSimulations | None = None) -> str:
    """Returns the report page of a finished run directory (which holds result.json and
    config.toml, and may hold fitness.png, filmstrip.png, run.mp4 and the exports);
    writes the population glbs its 3D view shows where they are missing (from the run's
    simulations where given, ``view3d.view_data``)."""
    run_dir = Path(run_dir)
    result = RunRecord.load(run_dir)
    population = result.population
    e = html.escape
    rows = "\n".join(
        f"<tr><td>{e(label)}</td><td class=best>{row.best + 1}</td><td class=cloned>{_numbers(row.cloned)}</td>"
        f"<td class=elite>{_numbers(row.elite)}</td><td>{_psi(row.best_member.fitness)}</td>"
        f"<td>{int(row.standing.sum())}/{population}</td></tr>"
        for label, row in _rows(result)
    )
    verdict = (
        f"every skeleton stands after {result.iterations} iterations"
        if result.success
        else f"{result.standing_at_end} of {population} stand after {result.iterations} iterations"
    )
    if result.stages:  # a staged run: how each stage went
        if not result.success:
            verdict = (
                f"{result.standing_at_end} of {population} at the goal of stage {result.failed_stage} "
                f"after {result.iterations} iterations"
            )
        went = [f"{st.name} {'reached' if st.success else 'FAILED'} in {st.iterations}" for st in result.stages]
        verdict += f" (stages: {', '.join(went)})"
    wall = result.timings.get("wall_s")
    facts = [
        f"seed {result.seed}",
        f"{population} skeletons",
        f"active bones {', '.join(str(b) for b in result.active_bones)}",
        f"{result.evaluations} evaluations",
    ] + ([f"{wall:.1f} s"] if wall is not None else [])

    def figure(name: str, alt: str, caption: str) -> str:
        path = run_dir / name
        if not path.is_file():
            return f"<p class=missing>No {e(name)} in this run directory.</p>"
        return f'<figure><img src="{_data_uri(path)}" alt="{e(alt)}"><figcaption>{caption}</figcaption></figure>'

    if (run_dir / "run.mp4").is_file():
        video = (
            '<video controls preload="auto" src="run.mp4"></video>'
            "<p class=note>The video is the file run.mp4 beside this page.</p>"
        )
    else:
        video = (
            "<p class=missing>The video is missing: run.mp4 was not rendered (no OpenGL, or --no-render). "
            "Render it with <code>skelevo render RUN_DIR</code>.</p>"
        )
    view = view_html(run_dir, simulations)  # before the list of exports: it may write population glbs
    present = [(name, what) for name, what in EXPORTS.items() if (run_dir / name).is_file()]
    populations = sorted(int(m[1]) for p in run_dir.iterdir() if (m := re.fullmatch(r"population-(\d+)\.glb", p.name)))
    present += [(f"population-{i}.glb", f"glTF (binary) of iteration {i}'s population") for i in populations]
    exports = "".join(f'<li><a href="{name}">{name}</a>: {e(what)}</li>' for name, what in present)
    exports_html = f"<ul>{exports}</ul>" if exports else "<p class=missing>No exports in this run directory.</p>"
    config_path = run_dir / "config.toml"
    config_text = config_path.read_text() if config_path.is_file() else "(no config.toml)"
    legend = (
        "<span class=best>red</span>: the best of the iteration; <span class=cloned>green</span>: replaced by "
        "mutated clones of the best; <span class=elite>blue</span>: the elite, passed on unchanged. "
        "Pale boxes: B1 (feet), B2 (hips), B3 (head)."
    )
    plot_caption = "Best and median Ψ per iteration, and how many skeletons stand."
    strip_caption = "The final pose of every skeleton, one row per iteration, coloured as in the video."
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>skelevo run: {e(run_dir.name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; max-width: 1000px; margin: 2em auto; padding: 0 1em; color: #222; }}
table {{ border-collapse: collapse; }}
th, td {{ border-bottom: 1px solid #ddd; padding: 0.25em 0.8em; text-align: left; }}
.v3d-stage canvas {{ display: block; width: 100%; }} .v3d-time {{ flex: 1; }}
.v3d-controls {{ display: flex; gap: 0.8em; align-items: center; margin: 0.4em 0; }}
.v3d-clock {{ font-variant-numeric: tabular-nums; min-width: 8em; }}
.best {{ color: #c81510; font-weight: bold; }} .cloned {{ color: #138a24; }} .elite {{ color: #1f4de9; }}
img, video {{ max-width: 100%; }} figure {{ margin: 1em 0; }} .missing {{ color: #a00; }} .note {{ color: #666; }}
pre {{ background: #f6f6f6; padding: 1em; overflow-x: auto; }}
</style>
</head>
<body>
<h1>skelevo run {e(run_dir.name)}</h1>
<p><strong>{e(verdict)}</strong>; {e("; ".join(facts))}.</p>
<h2>Iterations (Table II)</h2>
<table class=iterations>
<thead><tr><th>iteration</th><th>best</th><th>cloned + mutated</th><th>elite</th><th>best Ψ (m)</th>
<th>standing</th></tr></thead>
<tbody>
{rows}
</tbody>
</table>
<p>Skeletons are numbered 1 to {population}, left to right.</p>
<h2>How the best moves</h2>
{realism_html(result.document["best"])}
<h2>Fitness</h2>
{figure("fitness.png", "best and median fitness per iteration, and how many stand", plot_caption)}
<h2>3D view</h2>
{view}
<h2>Video</h2>
{video}
<p>{legend}</p>
<h2>Film strip (Fig. 3)</h2>
{figure("filmstrip.png", "final poses of every skeleton, one row per iteration", strip_caption)}
<h2>Exports</h2>
{exports_html}
<h2>Config</h2>
<pre>{e(config_text)}</pre>
</body>
</html>
"""


def write_report(run_dir: Path, simulations: RunSimulations | None = None) -> Path:
    """Writes report.html into a finished run directory; returns its path."""
    path = Path(run_dir) / "report.html"
    write_atomic(path, report_html(run_dir, simulations).encode())
    return path
