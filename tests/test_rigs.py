"""Your character: third-party rigs (``make assets``) imported, learned on, and handed
back on the rig, read by Blender and the Khronos validator."""

import json
import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import require_tool

from skelevo.cli import main
from skelevo.exports.gltf import _glb
from skelevo.rigs import export_onto, import_rig, read_rig
from skelevo.rigs.body import rig_body
from skelevo.rigs.mapping import MAPPABLE, REQUIRED_SEGMENTS, SIDES, bone_map, read_map_file, structure_map
from skelevo.rigs.onto import rig_for_run
from skelevo.skeleton import parse_skeleton

ROOT = Path(__file__).resolve().parent.parent
ASSETS = ROOT / "tests" / "assets"
BLENDER_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
MIXAMO = ASSETS / "bvh" / "test_freebvh.bvh"
CMU = ASSETS / "bvh" / "01_01.bvh"
FIGURE = ASSETS / "gltf" / "RiggedFigure" / "RiggedFigure.gltf"
SIMPLE = ASSETS / "gltf" / "RiggedSimple" / "RiggedSimple.gltf"
FIGURE_MAP = ROOT / "docs" / "examples" / "RiggedFigure.map.toml"


@pytest.fixture(autouse=True)
def assets():
    require_tool("the third-party rigs", (ASSETS / ".fetched").is_file(), "make assets")


def test_mixamo_and_cmu_names_map_onto_table_I_with_the_spine_found_by_structure():
    for path, hips, neck in ((MIXAMO, "mixamorig:Hips", "mixamorig:Neck"), (CMU, "Hips", "Neck1")):
        body = rig_body(read_rig(path))
        assert set(body.origins) == set(MAPPABLE), path
        names = {bone: body.rig.names[j] for bone, j in body.origins.items()}
        assert names["Spine1"] == hips and names["Head"] == neck
        assert names["L-UpperLeg"].endswith("LeftUpLeg") and names["R-Hand"].endswith("RightHand")


def test_an_unnamed_rig_is_mapped_from_its_tree_as_its_mapping_file_maps_it(capsys, tmp_path):
    text, body = import_rig(FIGURE, map_file=FIGURE_MAP)
    assert 1.4 < body.stature < 1.5  # the Khronos figure is 1.45 m tall, in metres
    out = tmp_path / "f.skeleton.toml"
    assert main(["skeleton", "--from", str(FIGURE), "--out", str(out)]) == 0
    assert "guessed from the tree" in capsys.readouterr().out
    assert tomllib.loads(out.read_text())["bones"] == tomllib.loads(text)["bones"]  # the same body


def _vrm_figure(tmp_path: Path, version: str, roles: dict[str, str]) -> Path:
    """The Khronos figure as a VRM avatar: its .gltf with a humanoid table of roles given as
    node names (node<index>), in VRM 1.0's or 0.x's form, beside its .bin."""
    document = json.loads(FIGURE.read_text())
    nodes = {role: int(name.removeprefix("node")) for role, name in roles.items()}
    if version == "1.0":
        bones = {role: {"node": node} for role, node in nodes.items()}
        table = {"VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": bones}}}
    else:
        table = {"VRM": {"humanoid": {"humanBones": [{"bone": r, "node": n} for r, n in nodes.items()]}}}
    document["extensions"] = table
    document["extensionsUsed"] = list(table)
    for part in FIGURE.parent.iterdir():
        shutil.copy(part, tmp_path / part.name)
    out = tmp_path / f"figure-vrm{version}.gltf"
    out.write_text(json.dumps(document))
    return out


def test_a_vrm_avatars_humanoid_table_names_its_bones_before_the_names_or_the_tree(tmp_path, capsys):
    bones = tomllib.loads(FIGURE_MAP.read_text())["bones"]
    roles = {"hips": "node2", "head": "node19"}  # the figure's neck joint as its head: what the table says goes
    for side, word in (("L", "left"), ("R", "right")):
        for segment in ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot"):
            roles[f"{word}{segment}"] = bones[f"{side}-{segment}"]
    expected = bone_map(read_rig(FIGURE), read_map_file(FIGURE_MAP, read_rig(FIGURE)))
    for version in ("1.0", "0.x"):
        rig = read_rig(_vrm_figure(tmp_path, version, roles))
        mapping = bone_map(rig)
        assert rig.names[mapping["Head"]] == "node19", version
        assert {b: j for b, j in mapping.items() if b != "Head"} == {b: j for b, j in expected.items() if b != "Head"}
    assert main(["skeleton", "--from", str(tmp_path / "figure-vrm1.0.gltf"), "--out", str(tmp_path / "v.toml")]) == 0
    assert "(from the file's VRM humanoid table)" in capsys.readouterr().out


def test_a_broken_vrm_humanoid_table_is_one_line_naming_the_file(tmp_path, capsys):
    path = _vrm_figure(tmp_path, "1.0", {"hips": "node2"})
    document = json.loads(path.read_text())
    document["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"] = ["hips"]  # a list where VRM 1.0 has a table
    path.write_text(json.dumps(document))
    assert main(["skeleton", "--from", str(path), "--out", str(tmp_path / "v.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "VRM humanoid table" in err
    assert not (tmp_path / "v.toml").exists()


def test_the_tree_alone_maps_the_named_rigs_as_their_names_do():
    for path in (MIXAMO, CMU):
        rig = read_rig(path)
        guessed, named = structure_map(rig), bone_map(rig)
        required = [f"{side}-{s}" for side in SIDES for s in REQUIRED_SEGMENTS] + ["Spine1", "Spine3", "Head"]
        assert {bone: guessed[bone] for bone in required} == {bone: named[bone] for bone in required}, path


def _bvh_variant(source: Path, out: Path, transform) -> Path:
    """Writes the BVH with every OFFSET (and End Site) mapped by transform(joint, offset)."""
    lines, stack, name = [], [], None
    for line in source.read_text().splitlines():
        words = line.split()
        if words[:1] in (["ROOT"], ["JOINT"]):
            name = words[1]
        elif words[:2] == ["End", "Site"]:
            name = f"{stack[-1]}/end"
        elif words[:1] == ["{"]:
            stack.append(name)
        elif words[:1] == ["}"]:
            stack.pop()
        elif words[:1] == ["OFFSET"]:
            offset = transform(stack, np.array([float(w) for w in words[1:4]]))
            line = "OFFSET " + " ".join(f"{v:.6f}" for v in offset)
        lines.append(line)
    out.write_text("\n".join(lines) + "\n")
    return out


def _rotation(axis: int, degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    i, j = [k for k in range(3) if k != axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def test_a_rig_in_metres_z_up_or_in_an_a_pose_gives_the_same_body_to_a_millimetre(tmp_path):
    """The Mixamo BVH is in centimetres, Y-up, in a T-pose."""
    z_up = _rotation(0, 90)  # Y-up to Z-up

    def a_pose(stack, offset):  # each arm below the shoulder turned 40 degrees down about the forward axis
        arm = next((n for n in stack if n.endswith("LeftArm") or n.endswith("RightArm")), None)
        if arm is None or stack[-1] == arm:
            return offset
        return _rotation(2, -40 if "Left" in arm else 40) @ offset

    variants = {
        "metres": _bvh_variant(MIXAMO, tmp_path / "m.bvh", lambda stack, o: o / 100),
        "z-up": _bvh_variant(MIXAMO, tmp_path / "z.bvh", lambda stack, o: z_up @ o),
        "a-pose": _bvh_variant(MIXAMO, tmp_path / "a.bvh", a_pose),
    }
    reference = parse_skeleton(import_rig(MIXAMO)[0], "cm")
    for name, path in variants.items():
        text, body = import_rig(path)
        skeleton = parse_skeleton(text, name)
        assert skeleton.stature == pytest.approx(reference.stature, abs=1e-3), name
        for bone, same in zip(skeleton.bones, reference.bones, strict=True):
            assert np.abs(np.subtract(bone.offset, same.offset)).max() <= 1e-3, (name, bone.name)
            assert np.abs(np.subtract(bone.com, same.com)).max() <= 1e-3, (name, bone.name)


def _glb_of(gltf: Path) -> bytes:
    document = json.loads(gltf.read_text())
    binary = (gltf.parent / document["buffers"][0].pop("uri")).read_bytes()
    return _glb(document, binary)


@pytest.mark.parametrize("case", ["not a humanoid", "truncated glb", "broken bvh", "unknown joint in the map"])
def test_bad_rigs_get_one_line_naming_the_file_exit_2_and_nothing_written(case, tmp_path, capsys):
    out = tmp_path / "x.skeleton.toml"
    args = ["skeleton", "--out", str(out)]
    if case == "not a humanoid":
        args += ["--from", str(SIMPLE)]
        expected = "not a humanoid"
    elif case == "truncated glb":
        broken = tmp_path / "figure.glb"
        broken.write_bytes(_glb_of(FIGURE)[:3000])
        args += ["--from", str(broken)]
        expected = "truncated"
    elif case == "broken bvh":
        broken = tmp_path / "broken.bvh"
        broken.write_text(MIXAMO.read_text().replace("JOINT mixamorig:LeftLeg", "JOINT", 1))
        args += ["--from", str(broken)]
        expected = "line"
    else:
        mapping = tmp_path / "bad.map.toml"
        mapping.write_text(FIGURE_MAP.read_text().replace('"node20"', '"node99"'))
        args += ["--from", str(FIGURE), "--map", str(mapping)]
        expected = "node99"
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err and "Traceback" not in err, err
    assert not out.exists() and list(tmp_path.glob("*.skeleton.toml")) == []


def _blender(path: Path, animation: str | None = None) -> dict:
    require_tool("Blender as a Python module", BLENDER_PYTHON.is_file(), "make blender (.venv-blender, PyPI bpy)")
    args = [str(BLENDER_PYTHON), str(ROOT / "tests" / "blender_rig.py"), str(path)] + ([animation] if animation else [])
    done = subprocess.run(args, capture_output=True, text=True, timeout=180)
    lines = [line for line in done.stdout.splitlines() if line.startswith("BLENDER-REPORT ")]
    assert done.returncode == 0 and lines, done.stderr[-2000:]
    return json.loads(lines[-1].removeprefix("BLENDER-REPORT "))


def _learn_and_export(
    rig: Path, tmp_path: Path, seed: int, extra: list[str] = (), task: str = "crouch"
) -> tuple[Path, dict]:
    skeleton = tmp_path / f"{rig.stem}.skeleton.toml"
    assert main(["skeleton", "--from", str(rig), "--out", str(skeleton), *extra]) == 0
    run_dir = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--task",
                task,
                "--skeleton",
                str(skeleton),
                "--seed",
                str(seed),
                "--no-render",
                "--out",
                str(run_dir),
            ]
        )
        == 0
    )
    result = json.loads((run_dir / "result.json").read_text())
    assert result["success"], "every skeleton stands"
    done = export_onto(run_dir, rig)
    assert done.joint_error <= 0.01  # metres: every mapped joint on its simulated bone
    assert done.foot_path_added <= 1e-3  # the retarget adds no sliding
    return run_dir, {str(Path(p).suffix): Path(p) for p in done.files}


def _stands_on_the_rig(report: dict, body, head: str, feet: tuple[str, str]) -> None:
    """At the last frame, the rig's head is above 85 % of its standing height and both
    feet are where they stand on the floor (within 2 cm). Blender's Z is the rig's Y-up;
    heights in metres above the floor through the import's scale and shift."""
    row = body.to_standing[2]
    assert abs(row[1]) == pytest.approx(body.scale)  # a Y-up rig: Blender's Z is its Y

    def height(value: float) -> float:
        return row[1] * value + row[3]

    standing = {name: body.canonical[body.rig.index(name)][2, 3] for name in (head, *feet)}
    assert height(report["last"][head]) >= 0.85 * standing[head]
    for foot in feet:
        assert abs(height(report["last"][foot]) - standing[foot]) <= 0.02, foot


def test_a_mixamo_rig_learns_to_stand_up_and_blender_plays_it_on_the_rig(tmp_path, capsys):
    run_dir, files = _learn_and_export(MIXAMO, tmp_path, seed=0)
    assert files.keys() == {".bvh"} and files[".bvh"].name == "test_freebvh-crouch.bvh"
    report = _blender(files[".bvh"])
    assert set(report["bones"]) == set(read_rig(MIXAMO).names)  # the rig's own hierarchy and names
    _stands_on_the_rig(report, _body(run_dir, MIXAMO), "mixamorig:Head", ("mixamorig:LeftFoot", "mixamorig:RightFoot"))


def test_a_cmu_rig_of_unknown_units_learns_at_the_stature_given(tmp_path, capsys):
    run_dir, files = _learn_and_export(CMU, tmp_path, seed=0, extra=["--stature", "1.7"])
    skeleton = tomllib.loads((run_dir / "skeleton.toml").read_text())
    assert skeleton["stature"] == pytest.approx(1.7) and skeleton["rig"]["file"] == "01_01.bvh"
    report = _blender(files[".bvh"])
    _stands_on_the_rig(report, _body(run_dir, CMU), "Head", ("LeftFoot", "RightFoot"))


def _validator_errors(path: Path) -> list[str]:
    node = shutil.which("node")
    validator = ROOT / "tools" / "node_modules" / "gltf-validator"
    require_tool("gltf-validator", node is not None and validator.is_dir(), "make tools (npm ci --prefix tools)")
    done = subprocess.run(
        [node, str(ROOT / "tools" / "validate-gltf.mjs"), str(path)], capture_output=True, text=True, timeout=60
    )
    issues = json.loads(done.stdout)["issues"]
    return sorted({m["code"] for m in issues["messages"] if m["severity"] == 0})


def test_the_khronos_figure_gets_its_own_mesh_back_with_one_more_animation(tmp_path, capsys):
    run_dir, files = _learn_and_export(FIGURE, tmp_path, FIGURE_SEED, ["--map", str(FIGURE_MAP)], task="chair")
    glb = files[".glb"]
    original, exported = json.loads(FIGURE.read_text()), _document(glb.read_bytes())
    for key in ("nodes", "meshes", "skins", "materials"):
        assert _without_trs(exported[key]) == _without_trs(original[key]), key
    assert len(exported["animations"]) == len(original["animations"]) + 1
    packed = tmp_path / "RiggedFigure-input.glb"  # the input as one file (the validator reads one file)
    packed.write_bytes(_glb_of(FIGURE))
    assert set(_validator_errors(glb)) <= set(_validator_errors(packed))  # no error the input rig did not have
    report = _blender(glb, "skelevo")
    for pose in ("rest", "last"):  # Blender calls an unnamed node <index> Node_<index>, skelevo node<index>
        report[pose] = {name.replace("Node_", "node"): z for name, z in report[pose].items()}
    _stands_on_the_rig(report, _body(run_dir, FIGURE), "node20", ("node9", "node5"))
    report = _blender(files[".bvh"])  # its joints as a BVH: the same names, the same last frame
    assert set(report["bones"]) == set(read_rig(FIGURE).names)
    _stands_on_the_rig(report, _body(run_dir, FIGURE), "node20", ("node9", "node5"))


# The figure's task is the chair: it stands up from it in 6 iterations with seed 0 (seeds 0-2:
# 3 of 3); its crouch, found with the feet flat since stop 22, fails seeds 0-7 (before, with
# the heels down, 3 of 6 stood). docs/benchmarks.md, "Your character".
FIGURE_SEED = 0


def _body(run_dir: Path, rig: Path):
    text = (run_dir / "skeleton.toml").read_text()
    return rig_for_run(run_dir, rig, parse_skeleton(text, "run"), text)


def _document(data: bytes) -> dict:
    length = int.from_bytes(data[12:16], "little")
    return json.loads(data[20 : 20 + length])


def _without_trs(items: list) -> list:
    """Returns glTF objects without their buffer layout (it moves into one chunk)."""
    return [{k: v for k, v in item.items() if not re.match(r"byteOffset|buffer$", k)} for item in items]
