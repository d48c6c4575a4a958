"""``magsticker scene check SCENE``: the parsed scene, or what is wrong with it."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    sc = sub.add_parser("scene", help="scene files").add_subparsers(dest="scene_command", required=True)
    chk = sc.add_parser("check", help="print the parsed scene or what is wrong with it")
    chk.add_argument("scene", help="a scene file, or a shipped scene's name (paper-disc, ...)")
    chk.set_defaults(func=cmd_scene_check)


def cmd_scene_check(args: argparse.Namespace) -> int:
    from ..spec.scene import describe, load_scene

    print(describe(load_scene(args.scene)))
    return 0
