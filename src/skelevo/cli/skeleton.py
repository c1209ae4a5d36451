"""``skelevo skeleton``: write a skeleton file for a body (de Leva) or for a rig (--from), or list the shipped ones."""

from __future__ import annotations

import argparse
from pathlib import Path

from skelevo.errors import ConfigError

EXIT_OK = 0


def add(sub, parents: dict[str, argparse.ArgumentParser]) -> None:
    sk = sub.add_parser(
        "skeleton", help="write a skeleton file for a body (de Leva) or for your rig (--from), or list the shipped ones"
    )
    sk.add_argument("--list", action="store_true", help="list the shipped skeletons")
    sk.add_argument(
        "--from", dest="rig", metavar="FILE", help="a humanoid rig (.glb, .gltf or .bvh): the body from its joints"
    )
    sk.add_argument("--map", metavar="MAP.toml", help="with --from: a [bones] table of skelevo bone = rig joint")
    sk.add_argument("--stature", type=float, help="m (with --from: default, the rig's height in its units)")
    sk.add_argument("--mass", type=float, help="kg (with --from: default 22 x stature squared)")
    sk.add_argument("--sex", choices=["male", "female"], help="with --from: default male")
    sk.add_argument("--neck", action="store_true", help="split the head into a Neck and a Head bone")
    sk.add_argument("--name", help="the skeleton's name (default: from sex, stature and mass)")
    sk.add_argument("--out", help=".skeleton.toml file to write")
    sk.set_defaults(handler=execute)


def execute(args: argparse.Namespace, argv: list[str]) -> int:
    from skelevo.anthropometry import generate, to_toml
    from skelevo.results import check_writable_file, write_atomic
    from skelevo.skeleton import load_skeleton, parse_skeleton, shipped_skeletons

    if args.list:
        for name in shipped_skeletons():
            sk = load_skeleton(name)
            print(f"{name}: {sk.sex}, {sk.stature:g} m, {sk.mass:g} kg, {len(sk.bones)} bones, {len(sk.joints)} joints")
        return EXIT_OK
    if args.rig is not None:
        return _from_rig(args)
    if args.map is not None:
        raise ConfigError("skelevo skeleton: --map goes with --from FILE")
    given = {"stature": args.stature, "mass": args.mass, "sex": args.sex, "out": args.out}
    missing = [f"--{key}" for key, value in given.items() if value is None]
    if missing:
        raise ConfigError(f"skelevo skeleton: needs {', '.join(missing)} (or --list)")
    try:
        document = generate(args.stature, args.mass, args.sex, name=args.name, neck=args.neck)
    except ValueError as exc:
        raise ConfigError(f"skelevo skeleton: {exc}") from None
    out = Path(args.out)
    check_writable_file(out)
    text = to_toml(document)
    sk = parse_skeleton(text, str(out))  # every check of a skeleton file holds before it is written
    write_atomic(out, text.encode())
    print(f"skelevo: wrote {out}: {sk.name}, {sk.mass:g} kg, {len(sk.bones)} bones")
    return EXIT_OK


def _from_rig(args: argparse.Namespace) -> int:
    from skelevo.results import check_writable_file, write_atomic
    from skelevo.rigs import describe, import_rig
    from skelevo.rigs.mapping import humanoid_map, names_map
    from skelevo.skeleton import parse_skeleton

    if args.out is None:
        raise ConfigError("skelevo skeleton: --from needs --out NAME.skeleton.toml")
    if args.neck:
        raise ConfigError("skelevo skeleton: --neck does not go with --from (the rig's body has Table I's 20 bones)")
    out = Path(args.out)
    check_writable_file(out)
    text, body = import_rig(
        args.rig, mass=args.mass, sex=args.sex or "male", stature=args.stature, map_file=args.map, name=args.name
    )
    sk = parse_skeleton(text, str(out))
    write_atomic(out, text.encode())
    units = {
        "stature given": "scaled to the stature given",
        "unknown units": "units unknown: scaled to 1.75 m (give --stature)",
    }
    guessed = ""
    if humanoid_map(body.rig):
        guessed = " (from the file's VRM humanoid table)"
    elif args.map is None and not names_map(body.rig):
        guessed = " (guessed from the tree, the names say nothing: check it, or give --map)"
    print(f"skelevo: {args.rig}: {len(body.rig.names)} joints; bones{guessed}: {describe(body.rig, body.origins)}")
    scaled = units.get(body.units, "in " + body.units)
    mass = f"{sk.mass:g} kg" + ("" if args.mass is not None else " (22 x stature squared; give --mass)")
    print(f"skelevo: wrote {out}: {sk.name}, {sk.sex}, {sk.stature:.3f} m ({scaled}), {mass}, {len(sk.bones)} bones")
    return EXIT_OK
