"""Builds the Blender extension zip from blender/extension (what Blender's
`blender --command extension build` makes, without needing Blender):

    python3 blender/build.py OUT_DIR        # writes OUT_DIR/skelevo-<version>.zip
"""

import sys
import tomllib
import zipfile
from pathlib import Path

SOURCE = Path(__file__).parent / "extension"


def build(out_dir: Path) -> Path:
    manifest = tomllib.loads((SOURCE / "blender_manifest.toml").read_text())
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{manifest['id']}-{manifest['version']}.zip"
    files = sorted(p for p in SOURCE.rglob("*") if p.is_file() and "__pycache__" not in p.parts)
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in files:
            archive.write(path, path.relative_to(SOURCE).as_posix())
    return target


if __name__ == "__main__":
    print(build(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("build")))
