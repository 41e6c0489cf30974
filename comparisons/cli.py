"""The `dambreak` command: run scenes, run and report campaigns, check them, run the demo, list scene keys."""
from __future__ import annotations

import argparse
import signal
import sys
from dataclasses import replace
from pathlib import Path

from comparisons.adapters import SOLVERS
from comparisons.adapters.base import RunOptions
from comparisons.campaign import Campaign, CampaignError
from comparisons.execution import SITTING_MIN, ClusterError, sittings_text, worker_count, worker_threads
from comparisons.runs import ResumeError
from comparisons.scene import SceneError, load_scene, schema_markdown


def _print_record(record, folder: Path, note: str = "", problem: str = "") -> None:
    extra = "".join(f" ({t})" for t in (record.reason, problem) if t)
    print(f"{record.scene:32s} {record.solver:9s} {record.status:15s} {record.wall_s:8.2f} s {note:6s} "
          f"{folder}{extra}")


def cmd_run(args) -> int:
    from comparisons.runs import run_folder, run_scene
    solvers = SOLVERS if args.solver == "all" else (args.solver,)
    scene = load_scene(args.scene, solvers=solvers, limits=not args.no_limits)
    options = RunOptions(resume=args.resume, ranks=args.ranks)
    failed = 0
    for solver in solvers:
        record = run_scene(scene, solver, Path(args.out), options)  # an interrupted run raises, once recorded
        _print_record(record, run_folder(scene, solver, Path(args.out)))
        failed += record.status == "failed"
    return 1 if failed else 0


def _validate(name: str, args, store: str) -> tuple[Campaign, int]:
    from comparisons.campaign import load_campaign
    from comparisons.execution import validate
    campaign = load_campaign(name, limits=not getattr(args, "no_limits", False))
    if getattr(args, "solver", None):  # a sitting for some solvers only (the others' entries are left as they are)
        campaign = replace(campaign, solvers=tuple(s for s in campaign.solvers if s in args.solver))
    if getattr(args, "tier", None):  # a sitting for some tiers only
        unknown = sorted(set(args.tier) - set(campaign.tiers))
        if unknown:
            raise SystemExit(f"dambreak validate: --tier {', '.join(unknown)}: {campaign.path} has no such tier "
                             f"(its tiers: {', '.join(campaign.tiers)})")
        campaign = replace(campaign, tiers={k: v for k, v in campaign.tiers.items() if k in args.tier},
                           scenes={k: v for k, v in campaign.scenes.items() if k in args.tier})
    if getattr(args, "scene", None):  # a sitting for some scenes only
        names = {scene.name for runs in campaign.scenes.values() for scene, _ in runs}
        unknown = sorted(set(args.scene) - names)
        if unknown:
            raise SystemExit(f"dambreak validate: --scene {', '.join(unknown)}: {campaign.path} has no such scene "
                             f"(its scenes: {', '.join(sorted(names))})")
        campaign = replace(campaign, scenes={t: tuple(x for x in runs if x[0].name in args.scene)
                                             for t, runs in campaign.scenes.items()})
    where = f"the cluster at {args.scheduler}" if getattr(args, "scheduler", None) else f"{args.jobs} local worker(s)"
    budget = getattr(args, "budget", None)
    print(f"campaign {campaign.name}: {len(campaign.runs)} runs on {where}, store {store}"
          + (f", budget {budget / 60:.4g} min" if budget else ""), file=sys.stderr)
    outcomes = validate(campaign, out=args.out, store=store, jobs=args.jobs, scheduler=getattr(args, "scheduler", None),
                        progress=True, budget_s=budget, fresh=getattr(args, "fresh", False),
                        segments=not getattr(args, "whole_runs", False))
    for o in outcomes:
        if o.record is None:
            why = o.waiting or o.store_problem or f"deferred: about {o.estimate_s:.0f} CPU s, beyond the budget"
            print(f"{o.run.scene.name:32s} {o.run.solver:9s} {'not run':15s} {'':8s}   {'':6s} ({why})")
        else:
            _print_record(o.record, o.run.folder(Path(store)), "stored" if not o.cached else "reused",
                          o.store_problem)
    failed = sum(o.record is not None and o.record.status == "failed" for o in outcomes)
    ran = sum(o.record is not None and not o.cached for o in outcomes)
    left = sum(o.record is None and not o.waiting for o in outcomes)
    unstored = sum(bool(o.store_problem) and o.record is not None for o in outcomes)  # budget stops are not errors
    print(f"\n{len(outcomes)} runs: {ran} run, {sum(o.cached for o in outcomes)} reused from the store, {failed} "
          f"failed, {left} left for a later call, {unstored} not stored"
          + (f", {sum(o.spared for o in outcomes)} fallbacks not needed" if any(o.spared for o in outcomes) else "")
          + (f", {sum(bool(o.waiting) and not o.spared for o in outcomes)} fallbacks waiting for the run they stand "
             "in for" if any(o.waiting and not o.spared for o in outcomes) else ""))
    return campaign, 1 if failed or unstored else 0


def cmd_validate(args) -> int:
    return _validate(args.campaign, args, args.store)[1]


def cmd_park(args) -> int:
    """Park each stopped run of the campaign in the runs folder into the store (comparisons.parking)."""
    from comparisons.campaign import load_campaign
    from comparisons.execution import can_resume
    from comparisons.parking import park
    campaign = load_campaign(args.campaign, limits=False)
    out, store = Path(args.out).resolve(), Path(args.store).resolve()
    stopped = [r for r in campaign.runs if r.folder(out).is_dir() and can_resume(r, r.folder(out))]
    refused = 0
    for run in stopped:
        said = park(run, run.folder(out), store)
        refused += said.startswith("not parked")
        print(f"{run.label}: {said}")
    print(f"{campaign.name}: {len(stopped)} stopped runs in {out}, {len(stopped) - refused} parked in {store}"
          + (" (commit them: a fresh clone resumes them)" if len(stopped) > refused else ""))
    return 1 if refused else 0


def cmd_status(args) -> int:
    from comparisons.campaign import load_campaign
    from comparisons.execution import CostModel, status
    from comparisons.machine import calibration_seconds
    campaign = load_campaign(args.campaign, limits=False)
    model = CostModel.fitted(Path(args.store), calibration_seconds()).scaled(campaign, Path(args.store))
    rows = status(campaign, Path(args.store), model, Path(args.out))
    finished = ("current", "failed-result", "not-applicable")
    done = [r for r in rows if r.state in finished]
    spared = [r for r in rows if r.state == "not-needed"]
    fallbacks = [r.estimate_s for r in rows if r.state == "fallback"]
    need = [r for r in rows if r.state not in (*finished, "not-needed", "fallback")]
    for r in rows:
        cost = f"{r.estimate_s:10.0f} CPU s" if r.estimate_s else " " * 16
        print(f"{r.run.label:60s} {r.state:15s} {cost}  {r.detail}")
    basis = "; ".join(f"{s}: {model.basis(s)}" for s in sorted({r.run.solver for r in need}))
    seconds = [r.estimate_s for r in need if r.estimate_s]
    print(f"\n{campaign.name}: {len(rows)} entries, {len(done)} current (failed runs that failed on their own "
          f"included: a result), " + (f"{len(spared)} fallbacks not needed, " if spared else "")
          + f"{len(need)} to run, about "
          f"{sum(seconds) / 3600:.3g} CPU hours on this machine ({basis or 'nothing to run'})"
          + (f"; {sittings_text(seconds, worker_count(), args.sitting_min, worker_threads(args.jobs))}"
             if seconds else "")
          + (f"; and up to {sum(fallbacks) / 3600:.3g} CPU hours more for {len(fallbacks)} fallback runs, each "
             "needed only if the run it stands in for fails on its own" if fallbacks else ""))
    return 0


def cmd_report(args) -> int:
    from comparisons.campaign import load_campaign
    from comparisons.report import write_report
    print(write_report(load_campaign(args.campaign, limits=False), store=args.store, reports=args.out))
    return 0


def cmd_check(args) -> int:
    from comparisons.campaign import load_campaign
    from comparisons.check import agreement, checks
    from comparisons.results import load_results
    campaign = load_campaign(args.campaign, limits=False)
    results = load_results(campaign, args.store)
    found = checks(results)
    if args.against:
        found += agreement(results, load_results(campaign, args.against))
    for c in found:
        print(c.line())
    failed = [c for c in found if not c.passed]
    print(f"check {campaign.name}: {len(found)} checks, {len(failed)} failed", file=sys.stderr)
    return 1 if failed else 0


def cmd_demo(args) -> int:
    from comparisons.report import write_report
    campaign, status = _validate("demo", args, args.store)
    print(write_report(campaign, store=args.store, reports=args.reports))
    return status


def cmd_stability(args) -> int:
    from comparisons.stability import CI_SCENES, STABILITY_SCENES, run_suite, write_table
    known = sorted(p.stem for p in STABILITY_SCENES.glob("*.toml"))
    unknown = [n for n in args.scenes if n not in known]
    if unknown:
        print(f"dambreak stability: no hard scene {', '.join(unknown)}; choose from {', '.join(known)}",
              file=sys.stderr)
        return 2
    names = args.scenes or (known if args.all else CI_SCENES)
    table = run_suite([STABILITY_SCENES / f"{n}.toml" for n in names], out=Path(args.out) / "stability")
    path = write_table(table, Path(args.reports) / "stability")
    print(path.read_text())
    print(f"written to {path.resolve()}")
    return 0 if table.ok.all() else 1


def cmd_equivalent(args) -> int:
    from comparisons.equivalence import EquivalenceError, declare
    try:
        same, lines = declare(args.solver, Path(args.store), Path(args.out), args.evidence, args.jobs,
                              baseline_revision=args.baseline)
    except EquivalenceError as exc:
        print(f"dambreak equivalent: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    print(f"\n{args.solver}: " + ("the working tree's code gives the stored results; their entries stay current"
                                  if same else "the results differ: nothing declared; the old entries are stale"))
    return 0 if same else 1


def cmd_keys(args) -> int:
    print(schema_markdown())
    return 0


def _stop(signum, frame):
    """SIGTERM as SIGINT: KeyboardInterrupt, which a run records as a failed, interrupted run before it stops
    the command."""
    raise KeyboardInterrupt(signal.Signals(signum).name)


STORE_HELP = "results store (default results/)"


def _campaign_run_options(p, jobs: int):
    p.add_argument("--jobs", type=_positive, default=jobs, help=f"parallel runs on this machine (default {jobs})")
    p.add_argument("--out", default="runs", help="runs folder: checkpoints, frames, cases (default runs/)")
    p.add_argument("--store", default="results", help=STORE_HELP)
    p.add_argument("--fresh", action="store_true", help="rerun every run, also those the store holds current")
    p.add_argument("--no-limits", action="store_true", help=NO_LIMITS)


def _duration(text: str) -> float:
    """'150m', '2h' or '90s' -> seconds, for argparse. A bare number is refused: '162' meant as minutes ran a
    162-second budget that deferred every long run."""
    units = {"s": 1, "m": 60, "h": 3600}
    if text and text[-1] not in units:
        raise argparse.ArgumentTypeError(f"needs a unit (s, m or h), such as {text}m or {text}s, got {text!r}")
    try:
        value = float(text[:-1]) * units[text[-1]]
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(f"must be a duration such as 150m, 2h or 90s, got {text!r}") from None
    if not (value > 0 and value < 1e8):
        raise argparse.ArgumentTypeError(f"must be a positive duration, got {text!r}")
    return value


NO_LIMITS = ("run scenes whose estimated CPU time (over 48 h) or memory (over this machine's) would otherwise be "
             "refused")


def _positive(text: str) -> int:
    """An integer >= 1, for argparse."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="dambreak", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run one scene through one solver or all")
    p.add_argument("scene", help="scene TOML file")
    p.add_argument("--solver", default="all", choices=(*SOLVERS, "all"))
    p.add_argument("--out", default="runs", help="output folder (default runs/)")
    p.add_argument("--resume", action="store_true", help="continue a stopped run: sph from its last checkpoint, "
                   "openfoam from its last complete write, on its ranks or on --ranks (refused, leaving the folder as it was, when "
                   "that is missing, corrupt or from another scene; swe reruns)")
    p.add_argument("--ranks", type=_positive, default=0, help="openfoam: MPI ranks (overrides the scene)")
    p.add_argument("--no-limits", action="store_true", help=NO_LIMITS)
    p.set_defaults(func=cmd_run)
    jobs = worker_count()
    p = sub.add_parser("validate", help="run a campaign's missing and stale runs into the results store")
    p.add_argument("campaign", help="campaign name (scenes/campaigns/<name>.toml) or file")
    _campaign_run_options(p, jobs)
    p.add_argument("--scheduler", help="address of a Dask scheduler to run on instead (e.g. tcp://host:8786)")
    p.add_argument("--budget", type=_duration, help="wall time to stay within, e.g. 150m, 2h, 90s: the runs that "
                   "fit it, shortest first; the rest are left for a later call")
    p.add_argument("--whole-runs", action="store_true", help="with --budget: start only the runs expected to end "
                   "within it, not a segment of a longer one (for a run whose state cannot be parked in the store: "
                   "it resumes only from the runs folder on the machine that ran it)")
    p.add_argument("--solver", action="append", choices=SOLVERS, help="only this solver's runs (repeatable), "
                   "for example to keep one solver's long runs going while another's code changes")
    p.add_argument("--tier", action="append", help="only this tier's runs (repeatable), for example to run one "
                   "resolution of a campaign")
    p.add_argument("--scene", action="append", help="only this scene's runs (repeatable; the scene's name)")
    p.set_defaults(func=cmd_validate)
    p = sub.add_parser("park", help="keep each stopped run of a campaign (stopped by hand: a budget's stops are "
                       "parked by validate) in the store, so that a fresh clone resumes it")
    p.add_argument("campaign")
    p.add_argument("--store", default="results", help=STORE_HELP)
    p.add_argument("--out", default="runs", help="runs folder holding the stopped runs (default runs/)")
    p.set_defaults(func=cmd_park)
    p = sub.add_parser("status", help="each entry of a campaign in the store: current, stale, missing or failed, "
                       "and the expected cost of each run it needs")
    p.add_argument("campaign")
    p.add_argument("--store", default="results", help=STORE_HELP)
    p.add_argument("--out", default="runs", help="runs folder, where stopped runs wait to resume (default runs/)")
    p.add_argument("--sitting-min", type=float, default=SITTING_MIN,
                   help=f"length of one budgeted call, for the count of calls the campaign needs (default {SITTING_MIN:g})")
    p.add_argument("--jobs", type=_positive, default=jobs,
                   help=f"parallel runs validate will use (default {jobs}): each run gets cores // jobs cores, "
                   "which bounds how many calls its longest run needs")
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("report", help="write reports/<campaign>/index.md and index.html from the results store")
    p.add_argument("campaign")
    p.add_argument("--out", default="reports", help="reports folder (default reports/)")
    p.add_argument("--store", default="results", help=STORE_HELP + " (or a runs folder)")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("check", help="evaluate the scenes' declared thresholds on a campaign's entries (CI)")
    p.add_argument("campaign")
    p.add_argument("--store", default="results", help=STORE_HELP + " (or a runs folder)")
    p.add_argument("--against", help="another store: also check that its entries agree with these")
    p.set_defaults(func=cmd_check)
    p = sub.add_parser("demo", help="the main job: validate the demo campaign, write its report, print its path")
    _campaign_run_options(p, jobs)
    p.add_argument("--reports", default="reports", help="reports folder (default reports/)")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("stability", help="run the stability suite (scenes/stability/) and write its table")
    p.add_argument("scenes", nargs="*", help="hard scenes to (re)run by name (default: the CI-sized ones)")
    p.add_argument("--all", action="store_true", help="every hard scene (long), not only the CI-sized ones")
    p.add_argument("--out", default="runs", help="runs folder (default runs/)")
    p.add_argument("--reports", default="reports", help="reports folder (default reports/)")
    p.set_defaults(func=cmd_stability)
    p = sub.add_parser("equivalent", help="rerun the evidence campaign's runs of a solver with the working tree's "
                       "code; when every table is identical to the stored one, keep that solver's entries current")
    p.add_argument("solver", choices=SOLVERS)
    p.add_argument("--evidence", default="equivalence", help="evidence campaign (default equivalence)")
    p.add_argument("--store", default="results", help=STORE_HELP)
    p.add_argument("--out", default="runs", help="runs folder for the reruns (default runs/)")
    p.add_argument("--jobs", type=int, default=jobs, help=f"parallel runs (default {jobs})")
    p.add_argument("--baseline", default="HEAD", metavar="COMMIT",
                   help="the commit whose code made the stored entries (default HEAD; another one to redo a "
                        "declaration after that code was committed over, e.g. a lost one)")
    p.set_defaults(func=cmd_equivalent)
    p = sub.add_parser("keys", help="print the table of scene keys and defaults")
    p.set_defaults(func=cmd_keys)
    args = parser.parse_args(argv)
    for name in ("out", "store", "against", "reports"):
        folder = Path(getattr(args, name, None) or ".")
        if folder.exists() and not folder.is_dir():
            parser.error(f"--{name} {folder}: exists and is not a folder")
    handlers = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("dambreak: interrupted; each run that was under way is recorded as failed", file=sys.stderr)
        return 130
    except SceneError as exc:
        print(f"dambreak: bad scene file\n{exc}", file=sys.stderr)
        return 2
    except CampaignError as exc:
        print(f"dambreak: bad campaign file\n{exc}", file=sys.stderr)
        return 2
    except (ClusterError, ResumeError) as exc:
        print(f"dambreak: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
