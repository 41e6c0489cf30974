"""The `dambreak` command: run scenes, run the demo, list scene keys."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from comparisons.scene import SOLVERS, SceneError, load_scene, schema_markdown

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


def _print_record(record, folder: Path) -> None:
    extra = f" ({record.reason})" if record.reason else ""
    print(f"{record.scene:32s} {record.solver:9s} {record.status:15s} {record.wall_s:8.2f} s  {folder}{extra}")


def cmd_run(args) -> int:
    from comparisons.runs import run_folder, run_scene
    scene = load_scene(args.scene)
    solvers = SOLVERS if args.solver == "all" else (args.solver,)
    options = {}
    if args.resume:
        options["resume"] = True
    if args.ranks:
        options["ranks"] = args.ranks
    failed = 0
    for solver in solvers:
        opts = {k: v for k, v in options.items() if (k == "resume" and solver == "sph") or
                (k == "ranks" and solver == "openfoam")}
        record = run_scene(scene, solver, Path(args.out), **opts)
        _print_record(record, run_folder(scene, solver, Path(args.out)))
        failed += record.status == "failed"
    return 1 if failed else 0


def cmd_demo(args) -> int:
    from comparisons.runs import run_folder, run_scene
    out = Path(args.out)
    for path in sorted(SCENES.glob("*.toml")):
        scene = load_scene(path)
        record = run_scene(scene, "swe", out)
        _print_record(record, run_folder(scene, "swe", out))
    print(f"\nThe outputs are under {out.resolve()}")
    return 0


def cmd_keys(args) -> int:
    print(schema_markdown())
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="dambreak", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run one scene through one solver or all")
    p.add_argument("scene", help="scene TOML file")
    p.add_argument("--solver", default="all", choices=(*SOLVERS, "all"))
    p.add_argument("--out", default="runs", help="output folder (default runs/)")
    p.add_argument("--resume", action="store_true", help="sph: continue from the last checkpoint")
    p.add_argument("--ranks", type=int, default=0, help="openfoam: MPI ranks (overrides the scene)")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("demo", help="the main job: run the shipped scenes and write their outputs")
    p.add_argument("--out", default="runs")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("keys", help="print the table of scene keys and defaults")
    p.set_defaults(func=cmd_keys)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except SceneError as exc:
        print(f"dambreak: bad scene file\n{exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
