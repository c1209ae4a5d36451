"""The report's interactive 3D view: the run's glb exports played by three.js in the page.

The page shows one choice at a time: an iteration's population side by side
(``population-<i>.glb``, coloured as Fig. 3: red the best, green the mutated clones, blue
the elite) or the best motion (``best.glb``), each skeleton with its boxes B1-B3, with
orbit, play/pause, a time slider and speed. Everything is inlined into report.html, so it
opens from disk (file://: Chromium refuses ES modules and fetches there) and offline: the
glbs gzipped and base64-coded (the page unzips them with DecompressionStream), the boxes
and colours as JSON, and three.js with the view's code (tools/view3d.js) as one classic
script, ``data/view3d.js``, that ``make tools`` bundles with esbuild from npm's three.

Why npm and not PyPI: the PyPI packages that carry three.js (pythreejs, anythreejs) carry
it inside Jupyter widget bundles, without GLTFLoader and OrbitControls as modules to import
(pythreejs's is three r97 of 2018) and with ipywidgets or anywidget as dependencies; a
page would have to dig three out of a widget's build. So the view needs the bundle, which
an install from a source checkout has after ``make tools``; without it the report says
so in one line and has everything else.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
from pathlib import Path

import numpy as np

from skelevo.errors import ConfigError
from skelevo.exports import export_populations, population_shift
from skelevo.exports.pose_track import TO_Y_UP
from skelevo.fitness import Goal, StageGoal
from skelevo.motion import RunSimulations, open_run
from skelevo.record import RunRecord
from skelevo.render import RED, colours

BUNDLE = Path(__file__).parent / "data" / "view3d.js"  # made by `make tools`; not in git
FPS = 30  # frames/s of the population glbs (the exports' default)
MAX_ITERATIONS = 8  # populations in the page, about 1.4 MB each (gzip + base64) for the default skeleton
HOW_TO_GET = (
    "The 3D view needs three.js, which this installation lacks: in the skelevo source run "
    "<code>make tools</code> (npm), then <code>skelevo render RUN_DIR</code> writes this page again."
)
NO_EXPORTS = (
    "No 3D view: this run directory has no best.glb (a run with --no-export); "
    "<code>skelevo export RUN_DIR</code> writes it, then <code>skelevo render RUN_DIR</code> this page."
)


def shown_iterations(iterations: int) -> list[int]:
    """Returns the iterations (1-based) whose populations the view offers: all of them up
    to MAX_ITERATIONS, else the first, the last and evenly spaced ones between."""
    if iterations <= MAX_ITERATIONS:
        return list(range(1, iterations + 1))
    return sorted({int(round(x)) for x in np.linspace(1, iterations, MAX_ITERATIONS)})


def _population_glbs(run_dir: Path, iterations: list[int], simulations: RunSimulations | None) -> Goal | StageGoal:
    """Writes population-<i>.glb of the iterations where it is missing or older than
    result.json (one batch of simulations, or none given the run's simulations); returns
    the goal the run's boxes come from."""
    result_time = (run_dir / "result.json").stat().st_mtime
    stale = [i for i in iterations if not _fresh(run_dir / f"population-{i}.glb", result_time)]
    if stale:  # on the run config's threads: the simulation is the same on any number
        return export_populations(run_dir, stale, FPS, threads=None, simulations=simulations)[1].goal
    _, evaluator = open_run(run_dir)
    with evaluator:
        return evaluator.goal


def _fresh(path: Path, since: float) -> bool:
    return path.is_file() and path.stat().st_mtime >= since


def _boxes(goal: Goal | StageGoal, shift: tuple[float, float, float]) -> list[dict]:
    """Returns B1-B3 (of a stage goal: its regions) in the glb's frame (Y-up metres), moved by
    shift, as {min, max}."""
    out = []
    for lower, upper in goal.boxes:  # a stage goal's regions, or B1-B3
        a, b = TO_Y_UP @ lower + shift, TO_Y_UP @ upper + shift
        out.append({"min": np.minimum(a, b).round(5).tolist(), "max": np.maximum(a, b).round(5).tolist()})
    return out


def _packed(path: Path) -> str:
    """Returns a file gzipped (deterministically: no time stamp) and base64-coded. Level 1:
    the default run's 8 glbs in 0.30 s instead of 0.50 s (level 6), 5 % larger."""
    return base64.b64encode(gzip.compress(path.read_bytes(), 1, mtime=0)).decode("ascii")


def view_data(run_dir: Path, simulations: RunSimulations | None = None) -> dict:
    """Returns what the page's view plays: its choices (one per shown iteration, then the
    best motion of best.glb, which must exist), each with its glb, the colour (RGB 0-1), x
    position (m) and label of each skeleton and their boxes; writes missing population
    glbs first (from simulations of the run where given: ``skelevo run`` shares the
    video's)."""
    run_dir = Path(run_dir)
    history = RunRecord.load(run_dir).history
    iterations = shown_iterations(len(history))
    goal = _population_glbs(run_dir, iterations, simulations)
    choices = []
    for i in iterations:
        row = history[i - 1]
        n = len(row.members)
        shifts = [population_shift(k, n) for k in range(n)]
        choices.append(
            {
                "name": f"iteration {i}: the population",
                "glb": _packed(run_dir / f"population-{i}.glb"),
                "colours": [list(c[:3]) for c in colours(row)],
                "slots": [s[0] for s in shifts],
                "labels": [str(k + 1) for k in range(n)],
                "boxes": [box for s in shifts for box in _boxes(goal, s)],
            }
        )
    choices.append(
        {
            "name": "the best motion (best.glb)",
            "glb": _packed(run_dir / "best.glb"),
            "colours": [list(RED[:3])],
            "slots": [0.0],
            "labels": [],
            "boxes": _boxes(goal, (0.0, 0.0, 0.0)),
        }
    )
    return {"fps": FPS, "choices": choices, "initial": len(iterations) - 1}


def view_html(run_dir: Path, simulations: RunSimulations | None = None) -> str:
    """Returns the report's 3D view section: the stage, its controls, the data and the
    script inline; or one line saying what is missing: the exports (best.glb) or three.js
    (the bundle). Writes the population glbs the view shows where they are missing
    (from simulations where given, see view_data)."""
    if not (Path(run_dir) / "best.glb").is_file():  # a run without exports (--no-export) gets no population glbs either
        return f"<p class=missing>{NO_EXPORTS}</p>"
    if not BUNDLE.is_file():
        return f"<p class=missing>{HOW_TO_GET}</p>"
    script = BUNDLE.read_text()
    if "</script" in script.lower():  # would end the inline script early
        raise RuntimeError(f"{BUNDLE} contains '</script'; it cannot be inlined")
    # The page loads nothing from the network, and names no URL either (three.js has the
    # XHTML namespace for createElementNS): JavaScript reads "\/" in a string as "/".
    script = script.replace("://", ":\\/\\/")
    try:
        data = json.dumps(view_data(run_dir, simulations), separators=(",", ":")).replace("</", "<\\/")
    except ConfigError as exc:  # e.g. a run directory without its seated state: the rest of the page stands
        return f"<p class=missing>No 3D view: {html.escape(str(exc))}</p>"
    legend = (
        "Drag to orbit, scroll to zoom, right-drag to pan. Colours as in the video; "
        "pale boxes: B1 (feet), B2 (hips), B3 (head) of each skeleton."
    )
    return f"""<div id=view3d>
<div class=v3d-stage></div>
<div class=v3d-controls>
<button class=v3d-play type=button>Pause</button>
<input class=v3d-time type=range min=0 max=1 step=0.0333 value=0 aria-label="time (s)">
<span class=v3d-clock></span>
<label>speed <select class=v3d-speed></select></label>
<label>show <select class=v3d-choice></select></label>
</div>
<p class=note>{html.escape(legend)}</p>
<script type="application/json" id="skelevo-3d-data">{data}</script>
<script>{script}</script>
</div>"""
