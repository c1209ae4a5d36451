"""skelevo for Blender: learn a get-up for the selected armature and get it as an Action.

A panel in the 3D view's sidebar (tab "skelevo"): the task, the body's mass and sex, seed
and population, the bone map (detected, editable), "Learn motion" with live progress and
Cancel, and the result as a new Action on the armature. The learning runs in skelevo's
own command (see pipeline.py for why and how it is found), so Blender stays responsive.
"""

from __future__ import annotations

import tempfile
import time
import webbrowser
from pathlib import Path

import bpy
from bpy.props import CollectionProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from . import keys, pipeline
from .motion import read_motion

_learning: pipeline.Learning | None = None  # at most one at a time
_armature_name = ""  # the armature it learns for
# What the panel shows of the last run: kept here, not in the scene, so that learning
# (or cancelling) changes nothing in the scene but the Action it adds at the end.
shown = {"status": "", "run_dir": ""}


class SkelevoPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    skelevo_command: StringProperty(
        name="skelevo command",
        subtype="FILE_PATH",
        description="The skelevo executable (empty: the one on PATH, or ~/.local/bin/skelevo)",
    )
    runs_folder: StringProperty(
        name="Runs folder",
        subtype="DIR_PATH",
        description="Where run folders go (empty: a skelevo folder beside the .blend file, or the temporary folder)",
    )

    def draw(self, context):
        self.layout.prop(self, "skelevo_command")
        self.layout.prop(self, "runs_folder")
        found = pipeline.find_skelevo(bpy.path.abspath(self.skelevo_command))
        self.layout.label(text=f"Using {found}" if found else "skelevo not found: see the README", icon="INFO")


class SkelevoBone(bpy.types.PropertyGroup):
    skelevo_bone: StringProperty()
    rig_bone: StringProperty(name="", description="The armature's bone that moves as this skelevo bone")


class SkelevoSettings(bpy.types.PropertyGroup):
    task: EnumProperty(name="Task", items=pipeline.TASKS, default="chair")
    task_file: StringProperty(name="Task file", subtype="FILE_PATH")
    mass: FloatProperty(
        name="Mass",
        description="The body's mass (0: 22 kg/m² x stature²)",
        min=0.0,
        max=300.0,
        default=0.0,
        unit="MASS",
    )
    sex: EnumProperty(name="Sex", items=(("male", "Male", ""), ("female", "Female", "")), default="male")
    seed: IntProperty(name="Seed", min=0, default=0)
    population: IntProperty(name="Population", min=2, max=1000, default=10)
    max_iterations: IntProperty(name="Iterations", description="At most this many per stage", min=1, default=40)


def _prefs(context) -> SkelevoPreferences:
    return context.preferences.addons[__package__].preferences


def _skelevo(context) -> str:
    command = pipeline.find_skelevo(bpy.path.abspath(_prefs(context).skelevo_command))
    if command is None:
        raise RuntimeError(
            "skelevo not found: install it (README, 'skelevo inside Blender') or set its path in the preferences"
        )
    return command


def _work_dir(context, armature, task: str, seed: int) -> Path:
    root = _prefs(context).runs_folder
    if root:
        base = Path(bpy.path.abspath(root))
    elif bpy.data.filepath:
        base = Path(bpy.data.filepath).parent / "skelevo"
    else:
        base = Path(tempfile.gettempdir()) / "skelevo"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return base / f"{keys.file_stem(armature.name)}-{keys.file_stem(pipeline.task_name(task))}-seed{seed}-{stamp}"


def _task(settings) -> str:
    return bpy.path.abspath(settings.task_file) if settings.task == "FILE" else settings.task


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" else None


def start_learning(context) -> pipeline.Learning:
    """Exports the active armature and starts the three skelevo commands (not waiting)."""
    global _learning, _armature_name
    if _learning is not None and _learning.state == "running":
        raise RuntimeError("skelevo is already learning; cancel it first")
    armature, settings = _armature(context), context.scene.skelevo
    command = _skelevo(context)  # what can be refused, before anything is written
    task = _task(settings)
    if settings.task == "FILE" and not Path(task).is_file():
        raise ValueError(f"no task file {settings.task_file!r}")
    work = _work_dir(context, armature, task, settings.seed)
    rig = work / f"{keys.file_stem(armature.name)}.glb"
    keys.export_rig(armature, rig)
    fps = context.scene.render.fps / context.scene.render.fps_base
    request = pipeline.Request(
        skelevo=command,
        rig=rig,
        task=task,
        seed=settings.seed,
        population=settings.population,
        max_iterations=settings.max_iterations,
        mass=settings.mass or None,
        sex=settings.sex,
        fps=max(1, round(fps)),
        bone_map={b.skelevo_bone: b.rig_bone for b in armature.skelevo_bones} or None,
    )
    _learning, _armature_name = pipeline.Learning(request), armature.name
    shown["run_dir"] = str(request.run_dir)
    return _learning


def finish_learning(context, learning: pipeline.Learning) -> tuple[set, str]:
    """After the commands end: the Action on the armature (done), or the reason (failed,
    cancelled). Returns (report type, one line)."""
    if learning.state == "cancelled":
        shown["status"] = "cancelled"
        return {"WARNING"}, "skelevo: cancelled; nothing was changed"
    if learning.state == "failed":
        shown["status"] = learning.error
        return {"ERROR"}, f"skelevo: {learning.error}"
    armature = bpy.data.objects.get(_armature_name)
    if armature is None or armature.type != "ARMATURE":
        shown["status"] = f"the armature {_armature_name!r} is gone; the motion is in {learning.request.run_dir}"
        return {"ERROR"}, f"skelevo: {shown['status']}"
    request = learning.request
    try:
        motion = read_motion(request.motion_file())
    except (OSError, ValueError) as error:
        shown["status"] = f"cannot read the learned motion: {error}"
        return {"ERROR"}, f"skelevo: {shown['status']}"
    name = f"{keys.file_stem(pipeline.task_name(request.task))}-seed{request.seed}"
    action = keys.make_action(armature, motion, name, context.scene.frame_current, request.fps)
    if not armature.skelevo_bones:  # the panel shows the map skelevo found, to check or edit
        _show_map(armature, pipeline.read_bone_map(request.skeleton_file))
    verdict = "every skeleton stands" if learning.all_stand else "not every skeleton stood: the best one's motion"
    shown["status"] = f"{action.name}: {verdict}, {learning.progress.iteration} iterations"
    return (
        {"INFO"} if learning.all_stand else {"WARNING"}
    ), f"skelevo: Action {action.name!r} ({verdict}); run in {request.run_dir}"


def _show_map(armature, bones: dict[str, str]) -> None:
    """Puts {skelevo bone: rig bone} in the armature's panel map."""
    armature.skelevo_bones.clear()
    for bone, joint in bones.items():
        item = armature.skelevo_bones.add()
        item.skelevo_bone, item.rig_bone = bone, joint


class SKELEVO_OT_detect_bones(bpy.types.Operator):
    """Find which of the armature's bones move as skelevo's 20 (shown below, editable)"""

    bl_idname = "skelevo.detect_bones"
    bl_label = "Detect bones"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return _armature(context) is not None

    def execute(self, context):
        import subprocess

        armature = _armature(context)
        try:
            with tempfile.TemporaryDirectory() as folder:
                rig = Path(folder) / f"{keys.file_stem(armature.name)}.glb"
                keys.export_rig(armature, rig)
                request = pipeline.Request(skelevo=_skelevo(context), rig=rig, task="crouch")
                done = subprocess.run(request.skeleton_command(), capture_output=True, text=True)
                if done.returncode != 0:
                    raise RuntimeError((done.stderr or done.stdout).strip().splitlines()[-1])
                bones = pipeline.read_bone_map(request.skeleton_file)
        except (RuntimeError, ValueError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        _show_map(armature, bones)
        self.report({"INFO"}, f"skelevo: {len(bones)} bones mapped")
        return {"FINISHED"}


class SKELEVO_OT_learn(bpy.types.Operator):
    """Learn a get-up for the active armature and key it as a new Action"""

    bl_idname = "skelevo.learn"
    bl_label = "Learn motion"
    bl_options = {"REGISTER"}

    _timer = None

    @classmethod
    def poll(cls, context):
        return _armature(context) is not None and (_learning is None or _learning.state != "running")

    def execute(self, context):  # scripts and tests: blocks until done
        try:
            learning = start_learning(context)
        except (RuntimeError, ValueError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        learning.wait()
        kind, line = finish_learning(context, learning)
        self.report(kind, line)
        return {"FINISHED"} if learning.state == "done" else {"CANCELLED"}

    def invoke(self, context, event):  # the button: runs while the interface stays live
        try:
            start_learning(context)
        except (RuntimeError, ValueError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self._timer = context.window_manager.event_timer_add(0.25, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            _learning.cancel()
        if event.type not in {"TIMER", "ESC"}:
            return {"PASS_THROUGH"}
        running = _learning.poll()
        shown["status"] = _learning.progress.summary()
        for area in context.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
        if running:
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        kind, line = finish_learning(context, _learning)
        self.report(kind, line)
        return {"FINISHED"} if _learning.state == "done" else {"CANCELLED"}


class SKELEVO_OT_cancel(bpy.types.Operator):
    """Stop learning; the scene stays as it was"""

    bl_idname = "skelevo.cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return _learning is not None and _learning.state == "running"

    def execute(self, context):
        _learning.cancel()
        shown["status"] = "cancelled"
        return {"FINISHED"}


class SKELEVO_OT_show_report(bpy.types.Operator):
    """Open the run's report (fitness, iterations, the population in 3D) in the web browser"""

    bl_idname = "skelevo.show_report"
    bl_label = "Show report"

    @classmethod
    def poll(cls, context):
        return bool(shown["run_dir"]) and (Path(shown["run_dir"]) / "report.html").is_file()

    def execute(self, context):
        webbrowser.open((Path(shown["run_dir"]) / "report.html").as_uri())
        return {"FINISHED"}


class SKELEVO_PT_panel(bpy.types.Panel):
    bl_label = "skelevo: learn a get-up"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "skelevo"

    def draw(self, context):
        layout, settings, armature = self.layout, context.scene.skelevo, _armature(context)
        if armature is None:
            layout.label(text="Select an armature", icon="ARMATURE_DATA")
            return
        layout.label(text=armature.name, icon="ARMATURE_DATA")
        layout.prop(settings, "task")
        if settings.task == "FILE":
            layout.prop(settings, "task_file")
        column = layout.column(align=True)
        for name in ("mass", "sex", "seed", "population", "max_iterations"):
            column.prop(settings, name)
        running = _learning is not None and _learning.state == "running"
        row = layout.row()
        row.operator(SKELEVO_OT_learn.bl_idname, icon="PLAY")
        if running:
            row.operator(SKELEVO_OT_cancel.bl_idname, icon="CANCEL")
        if shown["status"]:
            layout.label(text=shown["status"])
        if shown["run_dir"]:
            layout.label(text=shown["run_dir"])
            layout.operator(SKELEVO_OT_show_report.bl_idname, icon="URL")
        box = layout.box()
        box.operator(SKELEVO_OT_detect_bones.bl_idname, icon="BONE_DATA")
        for item in armature.skelevo_bones:
            box.prop_search(item, "rig_bone", armature.data, "bones", text=item.skelevo_bone)


CLASSES = (
    SkelevoPreferences,
    SkelevoBone,
    SkelevoSettings,
    SKELEVO_OT_detect_bones,
    SKELEVO_OT_learn,
    SKELEVO_OT_cancel,
    SKELEVO_OT_show_report,
    SKELEVO_PT_panel,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.skelevo = bpy.props.PointerProperty(type=SkelevoSettings)
    bpy.types.Object.skelevo_bones = CollectionProperty(type=SkelevoBone)


def unregister():
    if _learning is not None:
        _learning.cancel()
    del bpy.types.Object.skelevo_bones
    del bpy.types.Scene.skelevo
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
