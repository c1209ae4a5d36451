"""The exports reproduce the simulation: best.bvh and best.glb of a real run, read back
by our own readers, by the Khronos validator and by Blender."""

import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import require_tool

from skelevo.cli import main
from skelevo.config import load_config
from skelevo.exports.bvh import ORDERS, euler_angles
from skelevo.exports.pose_track import TO_Y_UP, quat_to_matrix
from skelevo.model import build_model
from skelevo.motion import frames_at, replay
from skelevo.skeleton import load_skeleton

ROOT = Path(__file__).resolve().parent.parent
BLENDER_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
VALIDATOR = ROOT / "tools" / "node_modules" / "gltf-validator"
THREE = ROOT / "tools" / "node_modules" / "three"
FPS = 30
TABLE_I = [b.name for b in load_skeleton().bones]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One iteration of the default experiment, seed 0 (its best skeleton stands);
    `skelevo run` exports best.bvh and best.glb at its end."""
    out = tmp_path_factory.mktemp("export") / "run"
    status = main(
        [
            "run",
            "--task",
            "crouch",
            "--out",
            str(out),
            "--threads",
            "2",
            "--seed",
            "0",
            "--max-iterations",
            "1",
            "--no-render",
        ]
    )
    assert status in (0, 1)
    return out


def simulated_positions(run_dir: Path, skeleton: int | None = None) -> tuple[np.ndarray, bool]:
    """Returns MuJoCo's world position of every bone at every exported frame of one
    skeleton (default the best), converted to Y-up (frames x bones x 3, m), and whether
    its motion ends standing."""
    motion = replay(run_dir, skeleton)
    config = load_config(run_dir / "config.toml")
    built = build_model(load_skeleton(run_dir / "skeleton.toml"), config.physics, config.tone)
    data = mujoco.MjData(built.model)
    positions = []
    for qpos in frames_at(motion, FPS):
        data.qpos[:] = qpos
        mujoco.mj_kinematics(built.model, data)
        positions.append(data.xpos[built.body_ids] @ TO_Y_UP.T)
    return np.array(positions), motion.standing


@pytest.fixture(scope="module")
def simulated(run_dir):
    return simulated_positions(run_dir)


@pytest.fixture(scope="module")
def pair_run(tmp_path_factory):
    """A run of two skeletons for one iteration whose export cannot write best.glb (a
    directory is in the way). Returns (run directory, exit status, stderr)."""
    root = tmp_path_factory.mktemp("pair")
    config = root / "pair.toml"
    config.write_text("[evolution]\npopulation = 2\nmax_iterations = 1\n")
    (root / "run" / "best.glb").mkdir(parents=True)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "skelevo.cli",
            "run",
            "--config",
            str(config),
            "--out",
            str(root / "run"),
            "--force",
            "--no-render",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    return root / "run", done.returncode, done.stderr


def _rotation(axis: str, degrees: np.ndarray) -> np.ndarray:
    """Returns rotation matrices (n x 3 x 3) about X, Y or Z by angles in degrees."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    out = np.tile(np.eye(3), (len(degrees), 1, 1))
    out[:, i, i], out[:, j, j], out[:, i, j], out[:, j, i] = c, c, -s, s
    return out


def read_bvh(path: Path) -> tuple[list[str], float, np.ndarray]:
    """Returns the joint names, frame time and the world position of every joint at every
    frame (frames x joints x 3), applying OFFSETs and Euler channels down the tree."""
    lines = [line.split() for line in path.read_text().splitlines() if line.strip()]
    assert lines[0] == ["HIERARCHY"]
    joints, stack, k = [], [], 1
    while lines[k][0] != "MOTION":
        word = lines[k][0]
        if word in ("ROOT", "JOINT"):
            joints.append({"name": lines[k][1], "parent": stack[-1] if stack else None})
        elif word == "OFFSET" and lines[k - 2][0] != "End":
            joints[-1]["offset"] = np.array(lines[k][1:4], dtype=float)
        elif word == "CHANNELS":
            joints[-1]["channels"] = lines[k][2:]
        elif word == "{":
            stack.append(len(joints) - 1 if lines[k - 1][0] != "End" else None)
        elif word == "}":
            stack.pop()
        k += 1
    assert lines[k + 1][0] == "Frames:" and lines[k + 2][:2] == ["Frame", "Time:"]
    frames, frame_time = int(lines[k + 1][1]), float(lines[k + 2][2])
    motion = np.array(lines[k + 3 :], dtype=float)
    assert motion.shape == (frames, sum(len(j["channels"]) for j in joints))
    world_rotation, world_position, column = {}, {}, 0
    for j, joint in enumerate(joints):
        rotation = np.tile(np.eye(3), (frames, 1, 1))
        position = np.zeros((frames, 3))
        for channel in joint["channels"]:
            values = motion[:, column]
            column += 1
            if channel.endswith("position"):
                position[:, "XYZ".index(channel[0])] = values
            else:
                rotation = rotation @ _rotation(channel[0], values)
        parent = joint["parent"]
        if parent is None:
            world_position[j] = position + joint["offset"]
            world_rotation[j] = rotation
        else:
            world_position[j] = world_position[parent] + world_rotation[parent] @ joint["offset"]
            world_rotation[j] = world_rotation[parent] @ rotation
    names = [j["name"] for j in joints]
    return names, frame_time, np.stack([world_position[j] for j in range(len(joints))], axis=1)


def read_glb(path: Path) -> tuple[dict, bytes]:
    """Returns the JSON and binary chunks of a .glb, checking the container."""
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    json_length, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON"
    gltf = json.loads(data[20 : 20 + json_length])
    bin_length, bin_type = struct.unpack_from("<I4s", data, 20 + json_length)
    assert bin_type == b"BIN\0"
    start = 28 + json_length
    return gltf, data[start : start + bin_length]


def accessor(gltf: dict, binary: bytes, index: int) -> np.ndarray:
    """Returns an accessor's data as (count x width) floats or ints."""
    acc = gltf["accessors"][index]
    view = gltf["bufferViews"][acc["bufferView"]]
    dtype = {5126: "<f4", 5121: "u1", 5123: "<u2", 5125: "<u4"}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    offset = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=offset).reshape(-1, width)


def glb_joint_positions(gltf: dict, binary: bytes, skin: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Returns a skin's key times and the world position of each of its joints at each
    (frames x joints x 3), composing node TRS down the tree with the animated values."""
    nodes, joints = gltf["nodes"], gltf["skins"][skin]["joints"]
    (animation,) = gltf["animations"]
    inputs = {c["target"]["node"]: animation["samplers"][c["sampler"]]["input"] for c in animation["channels"]}
    times = accessor(gltf, binary, inputs[joints[0]])[:, 0]
    frames = len(times)
    translation = {n: np.tile(node.get("translation", [0, 0, 0]), (frames, 1)) for n, node in enumerate(nodes)}
    rotation = {n: np.tile(node.get("rotation", [0, 0, 0, 1]), (frames, 1)) for n, node in enumerate(nodes)}
    for channel in animation["channels"]:
        sampler = animation["samplers"][channel["sampler"]]
        if channel["target"]["node"] not in joints:
            continue
        assert sampler["interpolation"] == "LINEAR"
        assert np.array_equal(accessor(gltf, binary, sampler["input"])[:, 0], times)
        target = {"translation": translation, "rotation": rotation}[channel["target"]["path"]]
        target[channel["target"]["node"]] = accessor(gltf, binary, sampler["output"])
    parent = {c: n for n, node in enumerate(nodes) for c in node.get("children", [])}
    world: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def world_of(n: int) -> tuple[np.ndarray, np.ndarray]:
        if n not in world:
            local_r = quat_to_matrix(rotation[n].astype(float))
            if n in parent:
                parent_r, parent_p = world_of(parent[n])
                world[n] = (parent_r @ local_r, parent_p + np.einsum("fij,fj->fi", parent_r, translation[n]))
            else:
                world[n] = (local_r, translation[n].astype(float))
        return world[n]

    return times, np.stack([world_of(j)[1] for j in joints], axis=1)


def validate(path: Path) -> dict:
    """Returns the Khronos glTF validator's issues for a file (skips or fails without it)."""
    node = shutil.which("node")
    require_tool("gltf-validator", node is not None and VALIDATOR.is_dir(), "make tools (npm ci --prefix tools)")
    done = subprocess.run(
        [node, str(ROOT / "tools" / "validate-gltf.mjs"), str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return json.loads(done.stdout)["issues"]


def test_every_euler_order_recomposes_the_rotation_it_decomposed():
    rng = np.random.default_rng(0)
    quats = rng.normal(size=(200, 4))
    matrices = quat_to_matrix(quats / np.linalg.norm(quats, axis=1, keepdims=True))
    for order in ORDERS:
        angles = np.degrees(euler_angles(matrices, order))
        first, middle, last = (_rotation("XYZ"[axis], angles[:, k]) for k, axis in enumerate(order))
        recomposed = first @ middle @ last
        assert np.abs(recomposed - matrices).max() < 1e-9, order


def test_y_up_is_a_rotation_that_stands_the_body_up_facing_plus_z():
    assert np.allclose(TO_Y_UP @ TO_Y_UP.T, np.eye(3)) and np.linalg.det(TO_Y_UP) == pytest.approx(1.0)
    up, forward = TO_Y_UP @ [0, 0, 1], TO_Y_UP @ [1, 0, 0]  # MuJoCo's up and the body's forward
    assert np.array_equal(up, [0, 1, 0]) and np.array_equal(forward, [0, 0, 1])


def test_a_run_ends_by_writing_the_best_motion_as_bvh_and_glb(run_dir, simulated):
    _, standing = simulated
    assert standing, "the fixture's best skeleton must stand for the checks below"
    assert (run_dir / "best.bvh").stat().st_size > 0 and (run_dir / "best.glb").stat().st_size > 0


def test_the_bvh_rotations_reproduce_the_simulated_bone_positions_within_a_centimetre(run_dir, simulated):
    positions, _ = simulated
    names, frame_time, bvh_positions = read_bvh(run_dir / "best.bvh")
    assert sorted(names) == sorted(TABLE_I)  # declared depth first
    bvh_positions = bvh_positions[:, [names.index(name) for name in TABLE_I]]
    assert frame_time == pytest.approx(1 / FPS)
    assert bvh_positions.shape == positions.shape
    assert np.abs(bvh_positions - positions).max() < 0.01


def test_the_glb_animation_reproduces_the_simulated_bone_positions_within_a_centimetre(run_dir, simulated):
    positions, _ = simulated
    gltf, binary = read_glb(run_dir / "best.glb")
    assert [gltf["nodes"][j]["name"] for j in gltf["skins"][0]["joints"]] == TABLE_I
    times, glb_positions = glb_joint_positions(gltf, binary)
    assert np.allclose(times, np.arange(len(positions)) / FPS, atol=1e-6)
    assert glb_positions.shape == positions.shape
    assert np.abs(glb_positions - positions).max() < 0.01


def test_the_glb_inverse_bind_matrices_undo_the_rest_pose(run_dir):
    gltf, binary = read_glb(run_dir / "best.glb")
    skin = gltf["skins"][0]
    inverse_bind = accessor(gltf, binary, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    rest = np.zeros((len(skin["joints"]), 3))
    for k, j in enumerate(skin["joints"]):  # rest pose: the nodes' own translations, no rotations
        node = gltf["nodes"][j]
        assert node.get("rotation", [0, 0, 0, 1]) == [0, 0, 0, 1]
        parents = [p for p, n in enumerate(gltf["nodes"]) if j in n.get("children", [])]
        rest[k] = np.array(node["translation"]) + (rest[skin["joints"].index(parents[0])] if parents else 0)
    assert np.allclose(inverse_bind[:, :3, 3], -rest, atol=1e-6)
    assert np.allclose(inverse_bind[:, :3, :3], np.eye(3))


def test_the_khronos_validator_finds_no_error_in_the_glb(run_dir):
    issues = validate(run_dir / "best.glb")
    assert issues["numErrors"] == 0, issues["messages"]


def test_three_js_plays_the_glb_through_the_simulated_poses(run_dir, simulated):
    positions, _ = simulated
    node = shutil.which("node")
    require_tool("three.js", node is not None and THREE.is_dir(), "make tools (npm ci --prefix tools)")
    frames = [*range(0, len(positions), 5), len(positions) - 1]
    done = subprocess.run(
        [node, str(ROOT / "tools" / "play-gltf.mjs"), str(run_dir / "best.glb"), *(str(f / FPS) for f in frames)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    played = json.loads(done.stdout)
    assert played["clip"] == "lying-seated-rising-standing" and sorted(played["bones"]) == sorted(TABLE_I)
    assert played["duration"] == pytest.approx((len(positions) - 1) / FPS, abs=1e-5)
    three_positions = np.array([[pose[name] for name in TABLE_I] for pose in played["at"]])
    assert np.abs(three_positions - positions[frames]).max() < 0.01


def test_blender_imports_both_files_with_the_20_bones_and_the_last_frame_standing(run_dir, simulated):
    require_tool("Blender as a Python module", BLENDER_PYTHON.is_file(), "make blender (.venv-blender, PyPI bpy)")
    frames = len(simulated[0])
    bvh, glb = str(run_dir / "best.bvh"), str(run_dir / "best.glb")
    done = subprocess.run(
        [str(BLENDER_PYTHON), str(ROOT / "tests" / "blender_import.py"), bvh, glb],
        capture_output=True,
        text=True,
        timeout=180,
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("BLENDER-REPORT ")]
    assert done.returncode == 0 and lines, done.stderr[-2000:]
    report = json.loads(lines[-1].removeprefix("BLENDER-REPORT "))
    for path in (bvh, glb):
        seen = report[path]
        assert sorted(seen["bone_names"]) == sorted(TABLE_I), path
        assert seen["keyframes"] == frames, path
        z = {name: bone["head"][2] for name, bone in seen["bones"].items()}  # Blender is Z-up; heads are joints
        neck, hips, ankles = z["Head"], max(z["L-UpperLeg"], z["R-UpperLeg"]), max(z["L-Foot"], z["R-Foot"])
        assert neck > hips + 0.4 and hips > ankles + 0.6, path
        assert 0.03 < ankles < 0.12, path  # ankle height of a person standing on the floor
        left, right = seen["bones"]["L-UpperLeg"]["head"], seen["bones"]["R-UpperLeg"]["head"]
        assert left[0] - right[0] > 0.15, path  # facing Blender's front (-Y), its left at +X: not mirrored
    for foot in ("L-Foot", "R-Foot"):  # the BVH's End Sites: toes on the sole, ahead of the ankle
        ankle, toe = report[bvh]["bones"][foot]["head"], report[bvh]["bones"][foot]["tail"]
        assert abs(toe[2]) < 0.03 and toe[1] < ankle[1] - 0.1
    bottom, top = report[glb]["mesh_z_range"]  # the skinned body: soles on the floor, top of the head
    stature = load_skeleton().stature
    assert abs(bottom) < 0.03 and abs(top - stature) < 0.05


def test_an_export_failure_at_the_end_of_a_run_keeps_the_run_and_says_so_in_one_line(pair_run):
    out, status, err = pair_run
    assert status in (0, 1) and (out / "result.json").is_file()
    assert err.count("\n") == 1 and "export" in err and "Traceback" not in err


def test_the_population_glb_moves_every_skeleton_as_simulated_side_by_side(pair_run):
    out = pair_run[0]
    assert main(["export", str(out), "--population"]) == 0
    gltf, binary = read_glb(out / "population-1.glb")
    assert len(gltf["skins"]) == 2
    for skin in range(2):
        positions, _ = simulated_positions(out, skin + 1)
        _, glb_positions = glb_joint_positions(gltf, binary, skin)
        left_to_right = np.array([(skin - 0.5) * 1.0, 0.0, 0.0])  # 1 m apart, skeleton 1 at -X
        assert np.abs(glb_positions - left_to_right - positions).max() < 0.01
    assert validate(out / "population-1.glb")["numErrors"] == 0


def test_export_of_a_directory_that_is_not_a_run_is_one_line_and_exit_two(tmp_path, capsys):
    status = main(["export", str(tmp_path)])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "result.json" in err


def test_an_animation_tools_frame_rate_is_exported_and_nonsense_rates_are_refused(run_dir, tmp_path, capsys):
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)  # the module's run keeps its 30 fps files
    assert main(["export", str(copy), "--fps", "24"]) == 0  # film's rate, as a Blender scene has by default
    gltf, binary = read_glb(copy / "best.glb")
    times, _ = glb_joint_positions(gltf, binary)
    motion = replay(copy)
    assert np.allclose(times, np.arange(len(frames_at(motion, 24))) / 24, atol=1e-6)
    duration = (len(motion.qpos) - 1) * motion.timestep
    assert times[-1] <= duration < times[-1] + 1 / 24
    capsys.readouterr()
    for rate in ("0", "241"):
        assert main(["export", str(copy), "--fps", rate]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--fps" in err and "1 to 240" in err
