"""The report's 3D view: report.html opened from disk in headless Chromium plays the run's
glb exports through the poses the simulation went through."""

import base64
import io
import json

import mujoco
import numpy as np
import pytest
from chromium import chromium, open_page
from conftest import require_tool
from PIL import Image

from skelevo import view3d
from skelevo.cli import main
from skelevo.exports import population_shift
from skelevo.exports.pose_track import TO_Y_UP
from skelevo.motion import frames_at, replay_members

FPS = 30  # the exports' frame rate: slider times on a frame are keyframes of the glb


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Two iterations of the default experiment, seed 0 (a skeleton is cloned at the
    first, so its population is red, green and blue); no video: the view needs none."""
    require_tool("three.js", view3d.BUNDLE.is_file(), "make tools (npm ci --prefix tools, then esbuild)")
    out = tmp_path_factory.mktemp("view3d") / "run"
    base = ["--task", "crouch", "--seed", "0", "--max-iterations", "2", "--threads", "2", "--no-render"]
    assert main(["run", "--out", str(out), *base]) in (0, 1)
    return out


@pytest.fixture(scope="module")
def page(run_dir):
    require_tool("chromium", chromium() is not None, "apt-get install chromium")
    with open_page(run_dir / "report.html") as page:
        screen = {"width": 1100, "height": 900, "deviceScaleFactor": 1, "mobile": False}
        page.call("Emulation.setDeviceMetricsOverride", screen)
        page.evaluate("window.skelevo3d.ready")
        yield page


def _history(run_dir):
    return json.loads((run_dir / "result.json").read_text())["history"]


def _choices(page) -> list[str]:
    return page.evaluate("[...document.querySelectorAll('.v3d-choice option')].map(o => o.textContent)")


def _choose(page, index: int) -> None:
    page.evaluate(
        f"""(() => {{ const s = document.querySelector('.v3d-choice'); s.value = '{index}';
            s.dispatchEvent(new Event('change')); return window.skelevo3d.choose({index}); }})()"""
    )


def _slide_to(page, seconds: float) -> list[list[float]]:
    """Moves the time slider as a person would; returns each skeleton's head (Y-up, m)."""
    return page.evaluate(
        f"""(() => {{ const s = document.querySelector('.v3d-time'); s.value = '{seconds}';
            s.dispatchEvent(new Event('input')); return window.skelevo3d.heads(); }})()"""
    )


def _stage_picture(page) -> np.ndarray:
    page.evaluate("document.querySelector('.v3d-stage').scrollIntoView()")
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    x, y, width, height = page.evaluate(
        "(() => { const r = document.querySelector('.v3d-stage').getBoundingClientRect();"
        " return [r.x + scrollX, r.y + scrollY, r.width, r.height]; })()"
    )
    clip = {"x": x, "y": y, "width": width, "height": height, "scale": 1}
    shot = page.call("Page.captureScreenshot", {"format": "png", "clip": clip})
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"))


def _heads_as_simulated(run_dir, skeletons, iteration, seconds: float) -> np.ndarray:
    """Returns MuJoCo's Head joint of some skeletons at a time of their whole motion,
    Y-up metres, each moved to its place in the population glb (skeletons x 3)."""
    replayed = replay_members(run_dir, skeletons, iteration)
    built = replayed.scene.built
    data = mujoco.MjData(built.model)
    head = built.body_ids[[b.name for b in built.skeleton.bones].index("Head")]
    heads = []
    for motion in replayed.motions:
        frames = frames_at(motion, FPS)
        data.qpos[:] = frames[min(round(seconds * FPS), len(frames) - 1)]
        mujoco.mj_kinematics(built.model, data)
        heads.append(TO_Y_UP @ data.xpos[head])
    return np.array(heads)


def test_the_page_works_offline_from_disk_and_offers_each_iteration_and_the_best_motion(run_dir, page):
    text = (run_dir / "report.html").read_text()
    assert "http://" not in text and "https://" not in text and "<script src" not in text
    assert {url.split(":")[0] for url in page.requests} <= {"file", "data", "blob"}  # nothing from the network
    offered = ["iteration 1: the population", "iteration 2: the population", "the best motion (best.glb)"]
    assert _choices(page) == offered
    assert [(run_dir / f"population-{i}.glb").is_file() for i in (1, 2)] == [True, True]
    speeds = page.evaluate("[...document.querySelectorAll('.v3d-speed option')].map(o => Number(o.value))")
    assert min(speeds) == 0.25 and max(speeds) == 2 and 1 in speeds
    assert page.errors == []


def test_the_canvas_draws_the_population_coloured_as_fig_3(run_dir, page):
    row = _history(run_dir)[0]
    assert row["cloned"] and row["elite"]  # all three colours are expected
    _choose(page, 0)
    _slide_to(page, 6.0)
    picture = _stage_picture(page).astype(int)
    r, g, b = picture[..., 0], picture[..., 1], picture[..., 2]
    assert picture.std(axis=(0, 1)).max() > 10  # not a blank canvas
    red = (r > 120) & (r > 2 * g) & (r > 2 * b)
    green = (g > 100) & (g > 1.5 * r) & (g > 1.3 * b)
    blue = (b > 120) & (b > 1.6 * r) & (b > 1.2 * g)
    # One red skeleton, some green and more blue ones: each colour covers a body's pixels.
    assert red.sum() > 500 and green.sum() > 500 and blue.sum() > red.sum()
    assert page.errors == []


def test_the_slider_poses_the_best_motion_as_the_simulation_went(run_dir, page):
    _choose(page, 2)
    seated, standing = 3.0, round(page.evaluate("window.skelevo3d.duration") * FPS) / FPS
    (at_seated,), (at_standing,) = _slide_to(page, seated), _slide_to(page, standing)
    simulated = [_heads_as_simulated(run_dir, [None], None, t)[0] for t in (seated, standing)]
    assert np.abs(np.array(at_seated) - simulated[0]).max() < 0.01
    assert np.abs(np.array(at_standing) - simulated[1]).max() < 0.01
    assert at_standing[1] > at_seated[1] + 0.5  # the head rose from seated to standing height
    assert page.errors == []


def test_play_moves_the_time_on_and_pause_holds_it(page):
    _slide_to(page, 1.0)  # moving the slider pauses
    frames = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => requestAnimationFrame(r))))"
    page.evaluate(frames)
    assert page.evaluate("window.skelevo3d.time") == pytest.approx(1.0, abs=1e-6)
    page.evaluate("document.querySelector('.v3d-play').click()")
    page.evaluate("new Promise(r => setTimeout(r, 300))")
    assert page.evaluate("window.skelevo3d.time") > 1.0
    page.evaluate("document.querySelector('.v3d-play').click()")
    held = page.evaluate("window.skelevo3d.time")
    page.evaluate(frames)
    assert page.evaluate("window.skelevo3d.time") == held
    assert page.errors == []


def test_each_skeleton_of_an_iteration_sits_in_its_place_and_moves_as_simulated(run_dir, page):
    _choose(page, 0)
    for seconds in (3.0, 6.0):  # seated in a row; rising (or falling)
        heads = np.array(_slide_to(page, seconds))
        n = len(heads)
        simulated = _heads_as_simulated(run_dir, list(range(1, n + 1)), 1, seconds)
        simulated += [population_shift(k, n) for k in range(n)]
        assert np.abs(heads - simulated).max() < 0.01, seconds
        if seconds == 3.0:
            assert np.all(np.diff(heads[:, 0]) > 0.5)  # skeleton 1 on the left, as the table numbers them
    assert page.errors == []


def test_without_three_js_the_report_has_everything_else_and_says_how_to_get_it_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(view3d, "BUNDLE", tmp_path / "missing.js")  # as on a machine without npm
    out = tmp_path / "run"
    base = ["--task", "crouch", "--seed", "0", "--max-iterations", "1", "--threads", "2", "--no-render"]
    assert main(["run", "--out", str(out), *base]) in (0, 1)
    page = (out / "report.html").read_text()
    lines = [line for line in page.splitlines() if "three.js" in line]
    assert len(lines) == 1 and "make tools" in lines[0]
    assert "<canvas" not in page and "skelevo-3d-data" not in page and "<h2>Iterations" in page
    assert not list(out.glob("population-*.glb"))  # nothing simulated for a view that cannot play


def test_a_long_run_offers_eight_iterations_from_the_first_to_the_last():
    assert view3d.shown_iterations(3) == [1, 2, 3]
    shown = view3d.shown_iterations(30)
    assert len(shown) == view3d.MAX_ITERATIONS == 8 and shown == sorted(set(shown))
    assert shown[0] == 1 and shown[-1] == 30


def test_a_run_without_exports_gets_no_population_glbs_and_a_line_saying_how_to_export(tmp_path):
    out = tmp_path / "run"
    base = ["--task", "crouch", "--seed", "0", "--max-iterations", "1", "--threads", "2", "--no-render", "--no-export"]
    assert main(["run", "--out", str(out), *base]) in (0, 1)
    page = (out / "report.html").read_text()
    assert "No 3D view" in page and "skelevo export RUN_DIR" in page and "skelevo-3d-data" not in page
    assert not list(out.glob("*.glb"))
