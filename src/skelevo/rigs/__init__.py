"""Your character: a rig read from glTF or BVH, a physics body built from its joints, and
the learned motion handed back on the rig (``skelevo skeleton --from``, ``skelevo export
--onto``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skelevo.anthropometry import Sex, to_toml
from skelevo.rigs.body import RigBody, rig_body, skeleton_document
from skelevo.rigs.mapping import describe, read_map_file
from skelevo.rigs.reading import Rig, read_rig


def import_rig(
    path: str | Path,
    *,
    mass: float | None = None,
    sex: Sex = "male",
    stature: float | None = None,
    map_file: str | Path | None = None,
    name: str | None = None,
) -> tuple[str, RigBody]:
    """Returns (the text of a .skeleton.toml file, the rig on that body) for a rig file.

    mass: kg (default 22 x stature², a body mass index of 22). stature: m (default: the
    rig's height in the units it suggests). map_file: a TOML [bones] table naming rig
    joints that the names do not give."""
    rig = read_rig(path)
    given = read_map_file(map_file, rig) if map_file is not None else None
    body = rig_body(rig, given, sex=sex, stature=stature)
    document = skeleton_document(body, mass=mass, sex=sex, name=name or Path(path).stem)
    return to_toml(document), body


@dataclass(frozen=True)
class OntoExport:
    """What ``export_onto`` wrote and measured: files (path: bytes), frames, fps; the
    worst distance over all frames between a rig joint at a bone's origin, as the file
    poses it, and that simulated bone (m); how much longer the retarget makes each
    foot's horizontal path than the simulated ankle's (m); seconds taken."""

    files: dict[str, int]
    frames: int
    fps: int
    joint_error: float
    foot_path_added: float
    seconds: float


def export_onto(run_dir: str | Path, rig_path: str | Path, fps: int = 30) -> OntoExport:
    """Writes the best whole motion of a run whose skeleton was imported from the rig
    at rig_path, on that rig: ``<rig>-<task>.glb`` (a glTF rig) and ``<rig>-<task>.bvh``
    in the run directory (see ``skelevo.rigs.onto``)."""
    from skelevo.exports import motion_frames
    from skelevo.motion import run_config
    from skelevo.results import write_atomic
    from skelevo.rigs import onto

    started = time.perf_counter()
    run_dir, rig_path = Path(run_dir), Path(rig_path)
    skeleton_text = (run_dir / "skeleton.toml").read_text()
    onto.imported_rig(skeleton_text, run_dir)  # before the replay: a run of no rig says so at once
    frames, built, _ = motion_frames(run_dir, fps=fps)
    body = onto.rig_for_run(run_dir, rig_path, built.skeleton, skeleton_text)
    motion = onto.rig_motion(body, built, frames, fps)
    task = Path(run_config(run_dir).task).name.removesuffix(".toml").removesuffix(".task")  # a name or a file
    stem = f"{rig_path.stem}-{task}"
    files = {}
    if body.rig.kind == "gltf":
        files[run_dir / f"{stem}.glb"] = onto.glb_onto(motion, f"skelevo {stem}")
    files[run_dir / f"{stem}.bvh"] = onto.bvh_onto(motion).encode()
    posed = onto.world_from_locals(body.rig, onto.written_locals(body.rig, motion.world)[0])  # as the file chains it
    for path, data in files.items():
        write_atomic(path, data)
    standing = np.einsum("ij,fnjk->fnik", body.to_standing, posed)[..., :3, 3]
    added = 0.0
    for side in ("L", "R"):
        rig_path_m = np.linalg.norm(np.diff(standing[:, body.origins[f"{side}-Foot"], :2], axis=0), axis=-1).sum()
        sim_path_m = np.linalg.norm(np.diff(motion.bone_origins[f"{side}-Foot"][:, :2], axis=0), axis=-1).sum()
        added = max(added, float(rig_path_m - sim_path_m))
    return OntoExport(
        files={str(path): len(data) for path, data in files.items()},
        frames=len(frames),
        fps=fps,
        joint_error=onto.joint_error(motion, posed),
        foot_path_added=added,
        seconds=time.perf_counter() - started,
    )


__all__ = ["OntoExport", "Rig", "RigBody", "describe", "export_onto", "import_rig", "read_rig", "rig_body"]
