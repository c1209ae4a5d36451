import json
import os
import shutil
import subprocess
import sys

import imageio_ffmpeg
import numpy as np
import pytest
from chromium import chromium, open_page
from conftest import require_gl, require_tool
from mp4 import read_mp4
from PIL import Image

from skelevo import view3d
from skelevo.cli import main
from skelevo.motion import replay_run
from skelevo.record import RunRecord
from skelevo.render import (
    FramePool,
    Labels,
    RowRenderer,
    annotate,
    colours,
    frame_size,
    render_run,
)

WIDTH, FPS, HOLD = 480, 10.0, 1.0  # small and few frames: the tests stay fast
# Makes EGL find no driver at all, as on a machine without the Debian packages: the real
# failure path, not a stand-in for it.
NO_GL = {"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """Two iterations of the default experiment with seed 0 (a skeleton stands at the first),
    rendered small by `skelevo render`."""
    require_gl()
    out = tmp_path_factory.mktemp("render") / "run"
    base = ["--task", "crouch", "--seed", "0", "--max-iterations", "2", "--threads", "2", "--no-render"]
    assert main(["run", "--out", str(out), *base]) in (0, 1)
    assert not (out / "run.mp4").exists()  # --no-render
    assert main(["render", str(out), "--width", str(WIDTH), "--fps", str(FPS), "--threads", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def clip_ends(run_dir):
    """Index of the last video frame of each iteration, from the run's motions: each
    iteration lasts until its slowest skeleton comes to rest, then holds its final poses."""
    motions = replay_run(run_dir, FPS, threads=2)
    lengths = [max(len(motions.motions[m]) for m in row) + round(HOLD * FPS) for row in motions.motion_of]
    return np.cumsum(lengths) - 1


def _history(run_dir):
    return json.loads((run_dir / "result.json").read_text())["history"]


def _video_frames(path) -> tuple[dict, list[np.ndarray]]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]


def _film_strip_rows(run_dir, iterations):
    strip = np.asarray(Image.open(run_dir / "filmstrip.png").convert("RGB"))
    assert strip.shape[0] % iterations == 0
    return np.split(strip, iterations)


def test_the_video_is_browser_playable_h264_showing_each_iteration_until_its_slowest_skeleton_rests(run_dir, clip_ends):
    mp4 = read_mp4((run_dir / "run.mp4").read_bytes())
    assert mp4.codec == "avc1"  # H.264
    assert mp4.top_level.index("moov") < mp4.top_level.index("mdat")  # faststart: plays while loading
    expected = clip_ends[-1] + 1
    assert mp4.samples == expected
    meta, frames = _video_frames(run_dir / "run.mp4")
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert len(frames) == expected and mp4.width == WIDTH and meta["size"] == (WIDTH, mp4.height)
    assert not list(run_dir.glob(".*tmp"))  # nothing half written left behind


def test_the_film_strip_has_one_row_per_iteration_and_each_ends_that_iterations_video(run_dir, clip_ends):
    history = _history(run_dir)
    rows = _film_strip_rows(run_dir, len(history))
    _, frames = _video_frames(run_dir / "run.mp4")
    assert rows[0].shape == frames[0].shape  # a row is a frame of the video
    for i, row in enumerate(rows):
        difference = np.abs(frames[clip_ends[i]].astype(int) - row.astype(int)).mean()
        assert difference < 6  # the same picture, but for the video's compression
    # The iterations differ (a clone replaced a skeleton), and so do their rows.
    assert np.abs(rows[0].astype(int) - rows[1].astype(int)).mean() > 0.5


def _colour_masks(picture: np.ndarray) -> dict[str, np.ndarray]:
    r, g, b = (picture[..., c].astype(int) for c in range(3))
    return {
        "red": (r > 110) & (r > 2 * g) & (r > 2 * b),
        "green": (g > 90) & (g > 1.6 * r) & (g > 1.4 * b),
        "blue": (b > 110) & (b > 2 * r) & (b > 1.3 * g),
    }


def test_the_film_strip_colours_the_best_red_the_cloned_green_and_the_elite_blue(run_dir):
    history = _history(run_dir)
    assert any(any(row["standing"]) for row in history)  # seed 0 has a skeleton standing: a real check
    for row, picture in zip(history, _film_strip_rows(run_dir, len(history)), strict=True):
        height, width = picture.shape[:2]
        body = picture[int(0.12 * height) : int(0.9 * height)]  # between the text and the numbers
        masks = _colour_masks(body)
        n = len(row["skeletons"])
        expected = {"red": [row["best"]], "green": row["cloned"], "blue": row["elite"]}
        for colour, members in expected.items():
            assert (masks[colour].sum() > 20) == bool(members), (row["iteration"], colour)
        for k, record in enumerate(row["skeletons"]):
            if not record["standing"]:
                continue  # a fallen body may lie across its neighbour's place
            colour = next(c for c, members in expected.items() if k + 1 in members)
            slot = slice(round((k + 0.25) * width / n), round((k + 0.75) * width / n))
            counts = {c: int(m[:, slot].sum()) for c, m in masks.items()}
            assert max(counts, key=counts.get) == colour and counts[colour] > 30, (row["iteration"], k + 1, counts)


def test_the_report_opens_in_chromium_without_errors_and_plays_the_video(run_dir):
    require_tool("chromium", chromium() is not None, "apt-get install chromium")
    text = (run_dir / "report.html").read_text()
    assert "http://" not in text and "https://" not in text  # works offline: nothing from the network
    history = _history(run_dir)
    with open_page(run_dir / "report.html") as page:
        video = page.evaluate(
            """new Promise(resolve => {
                const v = document.querySelector('video');
                const done = () => resolve({ready: v.readyState, duration: v.duration, width: v.videoWidth,
                                            error: v.error && v.error.code});
                if (v.readyState >= 2) done();
                else { v.addEventListener('loadeddata', done); v.addEventListener('error', done); }
            })"""
        )
        images = page.evaluate("[...document.images].map(i => i.complete && i.naturalWidth > 0)")
        table_rows = page.evaluate("document.querySelectorAll('table.iterations tbody tr').length")
        errors = page.errors
    frames = read_mp4((run_dir / "run.mp4").read_bytes()).samples
    assert video["error"] is None and video["ready"] >= 2  # its first frame is decoded and shown
    assert video["width"] == WIDTH and video["duration"] == pytest.approx(frames / FPS, abs=0.11)
    assert images == [True, True]  # the fitness plot and the film strip, embedded
    assert table_rows == len(history)
    assert errors == []


def test_the_fitness_plot_is_a_picture(run_dir):
    with Image.open(run_dir / "fitness.png") as plot:
        assert plot.format == "PNG" and plot.width > 300 and plot.height > 200


def _skelevo_without_gl(*argv):
    return subprocess.run(
        [sys.executable, "-m", "skelevo.cli", *argv],
        env={**os.environ, **NO_GL},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_without_opengl_a_run_still_writes_its_results_plots_and_report_and_says_how_to_render(tmp_path):
    out = tmp_path / "run"
    done = _skelevo_without_gl(
        "run", "--task", "crouch", "--out", str(out), "--seed", "0", "--max-iterations", "1", "--threads", "2"
    )
    assert done.returncode in (0, 1), done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "MUJOCO_GL" in lines[0] and "libegl1" in lines[0], done.stderr
    for name in ("result.json", "fitness.png", "report.html"):
        assert (out / name).is_file()
    assert not (out / "run.mp4").exists() and not (out / "filmstrip.png").exists()
    assert "The video is missing" in (out / "report.html").read_text()

    rendering = _skelevo_without_gl("render", str(out))
    assert rendering.returncode == 2
    assert len(rendering.stderr.strip().splitlines()) == 1 and "OpenGL" in rendering.stderr
    assert "Traceback" not in rendering.stderr + done.stderr
    assert not (out / "run.mp4").exists()


def test_view_without_a_display_says_so_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "display" in err[0]


@pytest.fixture(scope="module")
def motions(run_dir):
    return replay_run(run_dir, FPS, threads=2)


def _pictures(motions, workers):
    with FramePool(workers) as pool:
        return [picture for _, picture in pool.frames([motions], [None], WIDTH, round(HOLD * FPS))]


def test_two_rendering_processes_give_every_frame_byte_for_byte_as_one_process_does(motions, clip_ends):
    alone, shared = _pictures(motions, 1), _pictures(motions, 2)
    assert len(alone) == len(shared) == clip_ends[-1] + 1
    assert alone == shared
    # A real check: the frames differ from each other (the skeletons move), and each is a whole picture.
    width, height = frame_size(WIDTH, motions.motion_of.shape[1])
    assert len(set(alone)) > len(alone) // 2 and {len(p) for p in alone} == {width * height * 3}


def test_the_finite_floor_draws_the_pictures_of_mujocos_infinite_floor_but_for_stray_pixels(motions):
    # Its quads are the infinite floor's, their corners rounded another way: where a body
    # lies on the floor, a rare pixel can resolve the depth tie the other way.
    n = motions.motion_of.shape[1]
    with (
        RowRenderer(motions.scene.model, motions.goal, n, WIDTH, finite=True) as fast,
        RowRenderer(motions.scene.model, motions.goal, n, WIDTH, finite=False) as reference,
    ):
        differing = shown = 0
        for i, row in enumerate(motions.motion_of):
            rgba = colours(motions.history[i])
            for f in range(0, max(len(motions.motions[m]) for m in row), 2):
                qpos = np.array([motions.motions[m][min(f, len(motions.motions[m]) - 1)] for m in row])
                differing += int((fast.render(qpos, rgba) != reference.render(qpos, rgba)).any(axis=2).sum())
                shown += fast.width * fast.height
    assert differing <= shown * 1e-5


def test_labels_drawn_once_per_iteration_give_the_pixels_pillows_text_gives(motions):
    row = motions.motion_of[-1]
    with RowRenderer(motions.scene.model, motions.goal, len(row), WIDTH) as renderer:
        picture = renderer.render(np.array([motions.motions[m][0] for m in row]), colours(motions.history[-1]))
    height, width = picture.shape[:2]
    iterations = len(motions.history)
    for record in motions.history:
        reference = annotate(picture, record, iterations)
        assert Labels(record, iterations, width, height).draw(picture) == reference.tobytes()
        assert not np.array_equal(reference, picture)  # there is text


def test_a_rendering_process_that_fails_says_why_and_leaves_the_run_directory_as_it_was(run_dir, tmp_path, monkeypatch):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    before = sorted(p.name for p in copy.iterdir())
    monkeypatch.setenv("MUJOCO_GL", "nonexistent")  # this process has its OpenGL already; the workers fail
    with pytest.raises(RuntimeError, match="rendering process failed.*MUJOCO_GL"):
        render_run(copy, width=WIDTH, fps=FPS, workers=2)
    assert sorted(p.name for p in copy.iterdir()) == before  # no half-written video, nothing left over
    assert (copy / "run.mp4").read_bytes() == (run_dir / "run.mp4").read_bytes()


def test_skelevo_run_simulates_nothing_again_for_its_exports_video_and_3d_view_and_writes_what_each_writes_alone(
    tmp_path, simulated
):
    require_tool("three.js", view3d.BUNDLE.is_file(), "make tools (npm ci --prefix tools, then esbuild)")
    out = tmp_path / "run"
    assert main(
        ["run", "--task", "crouch", "--seed", "0", "--max-iterations", "2", "--threads", "2", "--out", str(out)]
    ) in (0, 1)
    history = RunRecord.load(out).history
    assert sum(simulated) == 0  # the evolution kept every motion: the exports, video and view take them
    glbs = sorted(out.glob("population-*.glb"))
    assert [p.name for p in glbs] == [f"population-{i}.glb" for i in range(1, len(history) + 1)]
    alone = tmp_path / "alone"
    shutil.copytree(out, alone)
    for name in ("run.mp4", "filmstrip.png", "report.html", *(p.name for p in glbs)):
        (alone / name).unlink()
    for i in range(1, len(history) + 1):
        assert main(["export", str(alone), "--population", "--iteration", str(i)]) == 0
    render_run(alone, threads=2)  # the video as `skelevo render` writes it, at skelevo run's size and rate
    for name in ("run.mp4", "filmstrip.png", *(p.name for p in glbs)):
        assert (alone / name).read_bytes() == (out / name).read_bytes(), name


def test_a_clip_plays_in_real_time_for_five_seconds_then_four_times_faster_until_its_slowest_skeleton_rests():
    from skelevo.motion import REAL_TIME_S, TIME_LAPSE, clip_times, time_lapse_from

    short = clip_times(3.0, 20)
    assert np.allclose(np.diff(short), 1 / 20) and short[-1] == pytest.approx(3.0)  # all of it in real time
    long = clip_times(12.0, 20)
    first = time_lapse_from(20)
    assert np.allclose(np.diff(long[:first]), 1 / 20) and long[first - 1] == pytest.approx(REAL_TIME_S)
    assert np.allclose(np.diff(long[first - 1 :]), TIME_LAPSE / 20)  # then every 4th frame's time
    assert 12.0 - TIME_LAPSE / 20 < long[-1] <= 12.0 + 1e-9  # on to the end
    assert len(long) == first + 35  # 7 s more in 35 frames instead of 140
