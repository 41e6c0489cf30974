"""Campaigns: the file format and its errors, scene overrides, the cache, failed and interrupted runs, the
checks, and the smoke campaign end to end through a Dask LocalCluster."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from comparisons.campaign import CampaignError, Run, load_campaign
from comparisons.adapters import REGISTRY
from comparisons.execution import (MIN_SEGMENT_S, SERIAL_BELOW_PARTICLES, CostModel, plan, run_threads, status,
                                     validate)
from comparisons.check import checks
from comparisons.cli import main
from comparisons.contract import RunRecord, read_run, write_run
from comparisons.results import load_results
from comparisons.runs import run_scene
from comparisons.scene import SceneError, load_scene
from swe import DamBreak
from conftest import HAVE_FOAM, NO_FOAM

ROOT = Path(__file__).parent.parent
SCENES = ROOT / "scenes"

TINY = """
name = "tiny"
source = "test: a small wet-bed dam break"
[tank]
length = 2.0
height = 0.5
gate_x = 0.5
[water]
h0 = 0.2
h1 = 0.04
[output]
end_time = 0.3
times = [0.3]
quantities = ["profile", "front"]
[reference]
window = [0.1, 0.3]
[sph]
dr = 0.02
[checks.sph]
front_speed_rel_error = 0.05
why = "test bound"
"""


def write_campaign(tmp_path, text, scene=TINY, name="camp"):
    """A campaign file in tmp_path naming the scene file tiny.toml by its absolute path."""
    (tmp_path / "tiny.toml").write_text(scene)
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace("TINY", str(tmp_path / "tiny.toml")))
    return path


def test_shipped_campaigns_load():
    smoke, demo, paper, conv = (load_campaign(n) for n in ("smoke", "demo", "paper", "convergence"))
    assert [r.label for r in smoke.runs if r.solver == "sph"] == ["h0_20/exp_koshizuka_oka/sph",
                                                                  "h0_20/sec3_wet_bed_h1_4.5/sph"]
    wet = next(r.scene for r in smoke.runs if r.scene.name == "sec3_wet_bed_h1_4.5")
    assert (wet.settings["sph"].dr, wet.settings["openfoam"].cell, wet.settings["sph"].dt, wet.end_time) == (0.5, 0.5, 0.0, 7.6)
    assert {t: len(s) for t, s in demo.scenes.items()} == {"h0_10": 1, "h0_20": 2, "h0_40": 1}
    assert {(s.settings["sph"].dr, s.settings["sph"].dt, s.settings["openfoam"].cell) for s, _ in paper.scenes["study"]} == {(0.1, 0.0002, 0.1)}
    # experiments at 4 tiers with every solver; section 3 at 5 (VOF at 4); section 5 at 5 (SPH at 4, VOF at 3)
    assert len(conv.runs) == 3 * 3 * 4 + 3 * (5 * 2 + 4) + 2 * (5 + 4 + 3)
    # every section-5 run is one of interface_convergence's (validate copies it from there)
    shared = {(r.solver, r.scene.digest(r.solver)) for r in load_campaign("interface_convergence").runs}
    sec5 = [r for r in conv.runs if r.scene.name.startswith("sec5")]
    assert len(sec5) == 24 and all((r.solver, r.scene.digest(r.solver)) in shared for r in sec5)


BAD = [  # (campaign text, key named, words)
    ('scenes = ["TINY"]\nsolvers = ["swe", "fluent"]\n[tiers.a]\n', "solvers", "one of 'swe'"),
    ('scenes = ["nowhere.toml"]\n[tiers.a]\n', "scenes", "no such scene file"),
    ('scenes = ["TINY"]\n', "tiers", "at least one table"),
    ('scenes = ["TINY"]\n[tiers.a]\nper_h0 = -2\n', "tiers.a.per_h0", "must be >= 0"),
    ('scenes = ["TINY"]\n[tiers.a]\nper_h0 = "fine"\n', "tiers.a.per_h0", "must be a number"),
    ('scenes = ["TINY"]\n[tiers.a]\nsph = { drr = 0.01 }\n', "sph.drr", "unknown key"),
    ('scenes = ["TINY"]\n[tiers.a]\nsph = { dr = -0.01 }\n', "sph.dr", "must be >= 0"),
    ('scenes = ["TINY"]\n[tiers.a]\nper_h0 = 20\nsph = { dr = 0.01 }\n', "tiers.a.per_h0", "not both"),
    ('scenes = ["TINY"]\n[tiers.a]\nper_h0 = 8\n', "tiny.toml", "water.h1 = 0.04 is 1.6 spacings"),
    ('scenes = ["TINY"]\n[tiers.a]\nscenes = ["other.toml"]\n', "tiers.a.scenes", "campaign's scenes"),
    ('scenes = ["TINY"]\n[overrides."other.toml"]\nsph = {dr = 0.1}\n[tiers.a]\n', "overrides.other.toml",
     "campaign's scenes"),
    ('scenes = ["TINY"]\nsolvers = ["sph"]\n[tiers.a]\n', "solvers", "must include 'swe'"),
    ('scenes = ["TINY"]\ncolour = "blue"\n[tiers.a]\n', "colour", "unknown key"),
    ('scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\nsolvers = ["openfoam"]\n', "tiers.a.solvers",
     "campaign's solvers"),
    ('scenes = ["TINY"]\n[tiers.a]\n[tiers.b]\nfallback_for = "z"\n', "tiers.b.fallback_for", "another tier"),
    ('scenes = ["TINY"]\n[tiers.a]\n[tiers.b]\nfallback_for = "a"\n[tiers.c]\nfallback_for = "b"\n',
     "tiers.c.fallback_for", "not itself a fallback"),
    ('scenes = ["TINY"]\n[tiers.a]\nsolvers = ["swe", "sph"]\n[tiers.b]\nfallback_for = "a"\n',
     "tiers.b.solvers", "repeats its solvers only"),
]


@pytest.mark.parametrize("text,key,words", BAD, ids=[b[1] + ":" + b[2] for b in BAD])
def test_bad_campaign_refused_naming_file_key_and_value(tmp_path, text, key, words):
    path = write_campaign(tmp_path, text)
    with pytest.raises(CampaignError) as err:
        load_campaign(path)
    line = next((li for li in str(err.value).splitlines() if key in li and words in li), None)
    assert line is not None, str(err.value)
    assert str(path) in line


def test_cli_reports_a_bad_campaign_without_traceback(tmp_path):
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\n[tiers.a]\nsph = { dr = -1.0 }\n')
    proc = subprocess.run([sys.executable, "-m", "comparisons.cli", "validate", str(path), "--out",
                           str(tmp_path / "runs")], capture_output=True, text=True)
    assert proc.returncode == 2 and "sph.dr" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_a_tier_runs_only_its_solvers(tmp_path):
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\n[tiers.a]\nper_h0 = 20\n[tiers.b]\nper_h0 = 40\n'
                          'solvers = ["swe", "sph"]\n')
    assert [(r.tier, r.solver) for r in load_campaign(path).runs] == [
        ("a", "swe"), ("a", "sph"), ("a", "openfoam"), ("b", "swe"), ("b", "sph")]


def test_a_budget_starts_a_resumable_run_longer_than_itself_and_defers_what_cannot_resume(tmp_path):
    """An hour on two workers: the runs that fit, shortest first on the first free worker; then the SPH run of
    10 h on the worker left with MIN_SEGMENT_S (it continues in a later call), but not on one left with less;
    never the SWE run longer than the budget (it cannot resume). A run that resumes goes before the others; without
    a budget every run starts, the longest first."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\n[tiers.a]\nper_h0 = 20\n[tiers.b]\nper_h0 = 40\n')
    runs = {(r.tier, r.solver): r for r in load_campaign(path).runs}
    budget = 3600.0
    seconds = {runs["a", "swe"].label: 1.0, runs["b", "swe"].label: 2 * budget, runs["a", "sph"].label: 10 * budget,
               runs["b", "sph"].label: 600.0, runs["a", "openfoam"].label: budget - MIN_SEGMENT_S,
               runs["b", "openfoam"].label: 2500.0}

    def chosen(*args, **kwargs):
        return [(r.tier, r.solver) for r in plan(list(runs.values()), seconds, 2, *args, **kwargs)]
    assert chosen(budget) == [("a", "swe"), ("b", "sph"), ("b", "openfoam"), ("a", "openfoam"), ("a", "sph")]
    assert chosen(None) == [("b", "swe"), ("a", "swe"), ("a", "sph"), ("a", "openfoam"), ("b", "openfoam"),
                            ("b", "sph")]
    assert chosen(budget, segments=False) == [("a", "swe"), ("b", "sph"), ("b", "openfoam"), ("a", "openfoam")]
    assert chosen(budget, frozenset({runs["a", "openfoam"].label})) == [  # resumed: first
        ("a", "swe"), ("a", "openfoam"), ("b", "sph"), ("b", "openfoam"), ("a", "sph")]
    seconds[runs["a", "openfoam"].label], seconds[runs["b", "openfoam"].label] = budget - 150.0, budget - 200.0
    # b, openfoam fits beside a, swe; a, openfoam does not fit: the 10 h SPH run takes the worker left with 3000 s,
    # and the 199 s left on the other are too few for a segment of a, openfoam
    assert chosen(budget) == [("a", "swe"), ("b", "sph"), ("b", "openfoam"), ("a", "sph")]


def test_overrides_pass_the_scene_checks_and_enter_the_digest():
    path = SCENES / "sec3_wet_bed_h1_4.5.toml"
    base = load_scene(path)
    finer = load_scene(path, overrides={"sph": {"dr": 0.05}})
    assert finer.settings["sph"].dr == 0.05 and finer.settings["openfoam"] == base.settings["openfoam"]
    assert finer.digest("sph") != base.digest("sph") and finer.digest("swe") == base.digest("swe")
    with pytest.raises(SceneError, match=r"\(with sph.dr = -1.0\): key 'sph.dr' = -1.0: must be >= 0"):
        load_scene(path, overrides={"sph": {"dr": -1.0}})
    with pytest.raises(SceneError, match="output.times.*must not pass output.end_time"):
        load_scene(path, overrides={"output": {"end_time": 1.0}})


def test_campaign_overrides_of_one_scene_apply_in_every_tier(tmp_path):
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\n[overrides."TINY"]\noutput = { end_time = 0.2, '
                          'times = [0.2] }\nreference = { window = [0.1, 0.2] }\n[tiers.a]\nper_h0 = 20\n'
                          '[tiers.b]\nper_h0 = 40\n')
    campaign = load_campaign(path)
    scenes = {t: s[0][0] for t, s in campaign.scenes.items()}
    assert {t: (s.end_time, s.settings["sph"].dr, s.settings["openfoam"].cell) for t, s in scenes.items()} == {
        "a": (0.2, pytest.approx(0.01), pytest.approx(0.01)), "b": (0.2, pytest.approx(0.005), pytest.approx(0.005))}


def test_an_unchanged_run_is_reused_and_a_changed_setting_reruns(tmp_path):
    text = 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\nswe = { dx = DX }\n'
    out = tmp_path / "runs"
    first = validate(load_campaign(write_campaign(tmp_path, text.replace("DX", "0.01"))), out, progress=False)
    folder = first[0].run.folder(out)
    assert [o.cached for o in first] == [False] and first[0].record.status == "ok"
    stamp = (folder / "run.json").stat().st_mtime_ns
    again = validate(load_campaign(tmp_path / "camp.toml"), out, progress=False)
    assert [o.cached for o in again] == [True] and (folder / "run.json").stat().st_mtime_ns == stamp
    changed = validate(load_campaign(write_campaign(tmp_path, text.replace("DX", "0.02"))), out, progress=False)
    assert [o.cached for o in changed] == [False]
    record, tables = read_run(folder)
    assert record.scene_digest != first[0].record.scene_digest
    assert np.diff(tables["profiles"].x.unique()[:2])[0] == pytest.approx(0.02)  # the new setting took effect
    # a corrupt stored result is not reused
    (first[0].run.folder(out / "store") / "fronts.csv").write_text("t,x_front\n0,0\n")
    assert [o.cached for o in validate(load_campaign(tmp_path / "camp.toml"), out, progress=False)] == [False]


def test_a_failed_run_is_recorded_reported_and_fails_its_check(tmp_path):
    """An SPH run whose density guard trips at its first step (density_bound 1e-4; hydrostatic compression
    alone exceeds it) is `failed` in its record, in the report and in `check`; it failed on its own, so the next
    call keeps it (a result of its code and scene); marked as stopped by the machine, it is run again."""
    from comparisons.report import write_report
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n'
                          '[tiers.a]\nsph = { density_bound = 0.0001 }\n')
    out, reports = tmp_path / "runs", tmp_path / "reports"
    outcomes = validate(load_campaign(path), out, jobs=1, progress=False)
    status = {o.run.solver: o.record.status for o in outcomes}
    assert status == {"swe": "ok", "sph": "failed"}
    sph = next(o for o in outcomes if o.run.solver == "sph")
    assert "density" in sph.record.reason and (sph.run.folder(out) / "log.txt").exists()
    html = write_report(load_campaign(path), out, reports)
    text = (html.parent / "index.md").read_text()
    assert "`a/tiny/sph` **failed**" in text and "density" in text
    runs = (html.parent / "runs.csv").read_text()
    assert "failed" in runs
    assert main(["check", str(path), "--store", str(out)]) == 1
    again = validate(load_campaign(path), out, jobs=1, progress=False)
    assert {o.run.solver: o.cached for o in again} == {"swe": True, "sph": True}
    entry = sph.run.folder(out / "store")
    record, tables = read_run(entry)
    record.reason = "interrupted at t = 0.01 s (resume with --resume)"
    write_run(entry, record, {k: v.to_dict("list") for k, v in tables.items()})
    third = validate(load_campaign(path), out, jobs=1, progress=False)
    assert {o.run.solver: o.cached for o in third} == {"swe": True, "sph": False}
    assert "density" in next(o for o in third if o.run.solver == "sph").record.reason


def test_a_sitting_for_one_solver_keeps_the_fallbacks_of_that_solver(tmp_path, capsys):
    """`--solver sph` on a campaign whose fallback tier also holds SWE runs: the sitting drops the SWE fallback
    and still runs the SPH one once its primary (tier a's SPH, density_bound 1e-4) fails on its own."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n'
                          '[tiers.a]\nsph = { density_bound = 0.0001 }\n[tiers.b]\nfallback_for = "a"\n')
    out, store = tmp_path / "runs", tmp_path / "store"
    main(["validate", str(path), "--out", str(out), "--store", str(store), "--jobs", "1", "--solver", "sph"])
    states = {"/".join(p.parts[-4:-1]): json.loads(p.read_text())["status"] for p in store.rglob("run.json")}
    assert states == {"a/tiny/sph": "failed", "b/tiny/sph": "ok"}, states


def test_a_fallback_tier_runs_only_where_the_tier_it_stands_in_for_failed_on_its_own(tmp_path):
    """Tier a's SPH run fails at its first step (density_bound 1e-4), tier c's runs. A sitting of the fallbacks
    alone (b for a, d for c) runs nothing: neither has failed yet. A whole call runs a, c and, in the same call,
    b (SPH and its SWE reference) once a failed; d stays unrun, `not-needed` in the status at no cost, and out
    of the results that reports and checks read."""
    from dataclasses import replace
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n'
                          '[tiers.a]\nsph = { density_bound = 0.0001 }\n[tiers.b]\nfallback_for = "a"\n'
                          '[tiers.c]\nsph = { alpha = 0.05 }\n[tiers.d]\nfallback_for = "c"\nsph = { alpha = 0.2 }\n')
    out = tmp_path / "runs"
    campaign = load_campaign(path)
    alone = replace(campaign, tiers={t: campaign.tiers[t] for t in "bd"}, scenes={t: campaign.scenes[t] for t in "bd"})
    first = validate(alone, out, jobs=1, progress=False)
    assert [o.record for o in first] == [None] * 4
    assert all("runs only if" in o.waiting and not o.spared for o in first), [o.waiting for o in first]
    outcomes = {o.run.label: o for o in validate(campaign, out, jobs=1, progress=False)}
    states = {label: (o.record.status if o.record else "not run") for label, o in outcomes.items()}
    assert states == {"a/tiny/swe": "ok", "a/tiny/sph": "failed", "b/tiny/swe": "ok", "b/tiny/sph": "ok",
                      "c/tiny/swe": "ok", "c/tiny/sph": "ok", "d/tiny/swe": "not run", "d/tiny/sph": "not run"}
    assert outcomes["d/tiny/sph"].waiting == "not needed: c/tiny/sph ran" and outcomes["d/tiny/sph"].spared
    again = {o.run.label: o for o in validate(campaign, out, jobs=1, progress=False)}  # d's SWE has a twin (c's):
    assert again["d/tiny/swe"].record is None and not (out / "store" / "d").exists()  # still neither run nor copied
    model = CostModel.fitted(out / "store", 1.0)
    rows = {r.run.label: r for r in status(campaign, out / "store", model)}
    assert {k: (r.state, r.estimate_s) for k, r in rows.items() if k.startswith("d/")} == {
        "d/tiny/swe": ("not-needed", 0.0), "d/tiny/sph": ("not-needed", 0.0)}
    assert rows["b/tiny/sph"].state == "current" and rows["a/tiny/sph"].state == "failed-result"
    from comparisons.results import fallbacks_not_run  # reports and checks leave the fallbacks not run out
    assert fallbacks_not_run(campaign, out / "store") == {"d/tiny/swe": "not needed: c/tiny/sph ran",
                                                          "d/tiny/sph": "not needed: c/tiny/sph ran"}
    assert sorted(r.run.label for r in load_results(campaign, out / "store")) == sorted(states)[:6]


def test_an_interrupted_campaign_leaves_failed_records(tmp_path):
    """Kill a campaign (main process and workers) while its runs are going: every run that had not finished
    is `failed` with 'did not finish', and nothing of it is read as a result."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n'
                          'output = { end_time = 20.0, times = [20.0] }\nreference = { window = [0.1, 20.0] }\n')
    out = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "comparisons.cli", "validate", str(path), "--jobs", "1", "--store", str(tmp_path / "store"), "--out",
                             str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    sph = out / "camp" / "a" / "tiny" / "sph"
    try:
        deadline = time.time() + 60
        while not (sph / "run.json").exists() and time.time() < deadline:  # the run has started: its
            time.sleep(0.2)                                                   # 'did not finish' record is there
        assert (sph / "run.json").exists()
        time.sleep(1.0)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    record, tables = read_run(sph)
    assert record.status == "failed" and "did not finish" in record.reason and tables == {}
    results = load_results(load_campaign(path), out)
    [c] = checks(results)
    assert not c.passed and "did not finish" in c.problem


def costed_past(case: Path, t: float) -> bool:
    """Whether a VOF case's progress.json gives the cost of a written time after t."""
    try:
        return any(float(k) > t for k in json.loads((case / "progress.json").read_text())["writes"])
    except (OSError, ValueError, KeyError):
        return False


@pytest.mark.openfoam
@pytest.mark.skipif(not HAVE_FOAM, reason=NO_FOAM)
def test_a_killed_campaign_resumes_its_vof_run_from_the_last_write_to_the_uninterrupted_fronts(tmp_path):
    """Kill a campaign while its VOF run is going (main process, worker and solver, as a budget's end or a lost
    machine does): the next call continues the run from its last complete write; the stored fronts are the
    uninterrupted run's to a micrometre, and its cost is over both calls."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "openfoam"]\n[tiers.a]\nper_h0 = 10\n'
                          'output = { end_time = 1.0, times = [0.5, 1.0] }\nreference = { window = [0.1, 1.0] }\n')
    out, store = tmp_path / "runs", tmp_path / "store"
    proc = subprocess.Popen([sys.executable, "-m", "comparisons.cli", "validate", str(path), "--jobs", "2",
                             "--store", str(store), "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    case = out / "camp" / "a" / "tiny" / "openfoam" / "case"
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not costed_past(case, 0.6):
            time.sleep(0.05)  # a write of the second segment has its cost in progress.json
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert costed_past(case, 0.6) and not any(case.glob("1"))
    model = CostModel.fitted(ROOT / "results", 0.05)  # the committed store's fit: any will do
    [vof] = [e for e in status(load_campaign(path), store, model, out) if e.run.solver == "openfoam"]
    done = 1.0 - vof.estimate_s / model.cpu_seconds(vof.run)  # what is left is what the resume does not redo
    # past 0.5: the kill may cut short the write past 0.6, and the run goes back to the one before
    assert 0.5 < done < 1.0 and f"resumes from {done:.0%} done" in vof.detail
    resumed = {o.run.solver: o for o in validate(load_campaign(path), out, store=store, jobs=2, progress=False)}
    straight = {o.run.solver: o for o in validate(load_campaign(path), tmp_path / "runs2", store=tmp_path / "store2",
                                                   jobs=2, progress=False)}
    record = resumed["openfoam"].record
    assert record.status == "ok" and not resumed["openfoam"].cached, record.reason
    assert len(record.notes["resumed_at"]) == 1 and 0.5 < record.notes["resumed_at"][0] < 1.0
    assert record.steps == straight["openfoam"].record.steps
    writes = json.loads((case / "progress.json").read_text())["writes"]
    wall_before, cpu_before = next(v for k, v in writes.items() if float(k) == record.notes["resumed_at"][0])
    assert 0 < wall_before < record.wall_s and 0 < cpu_before < record.cpu_s  # the killed call's seconds counted
    _, tables = read_run(resumed["openfoam"].run.folder(store))
    _, reference = read_run(straight["openfoam"].run.folder(tmp_path / "store2"))
    np.testing.assert_allclose(tables["fronts"].x_front, reference["fronts"].x_front, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(tables["fronts"].t, reference["fronts"].t)


def synthetic_sph(tmp_path, factor):
    """The tiny scene's real SWE run and an SPH record whose front runs `factor` times as far from the gate."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n')
    campaign = load_campaign(path)
    out = tmp_path / "runs"
    swe_run, sph_run = campaign.runs
    run_scene(swe_run.scene, "swe", out / "camp" / "a")
    _, swe = read_run(swe_run.folder(out))
    f = swe["fronts"]
    scene = sph_run.scene
    record = RunRecord(scene=scene.name, scene_file=str(scene.path), scene_digest=scene.digest("sph"),
                       solver="sph", status="ok")
    write_run(sph_run.folder(out), record, {"fronts": {"t": f.t.to_numpy(),
                                                       "x_front": 0.5 + factor * (f.x_front.to_numpy() - 0.5)}})
    return path, out


@pytest.mark.parametrize("factor,passes", [(1.03, True), (0.97, True), (1.08, False), (0.9, False)])
def test_check_fails_beyond_its_threshold_and_passes_within(tmp_path, factor, passes, capsys):
    """Threshold 0.05 on the front speed: a front 3 % fast or slow passes, 8 % fast or 10 % slow fails, with
    one line naming the scene, solver, quantity, value and threshold."""
    path, out = synthetic_sph(tmp_path, factor)
    assert main(["check", str(path), "--store", str(out)]) == (0 if passes else 1)
    [line] = capsys.readouterr().out.splitlines()
    assert line.startswith("PASS" if passes else "FAIL")
    assert f"scene=tiny tier=a solver=sph quantity=front_speed_rel_error value={abs(factor - 1):.4g} " \
           "threshold=0.05" in line


def test_smoke_campaign_end_to_end_through_a_local_cluster(smoke):
    campaign, out, outcomes = smoke
    assert len(outcomes) == 6 and all(not o.cached for o in outcomes)
    status = {o.run.label: o.record.status for o in outcomes}
    assert set(status.values()) == {"ok"}, status
    results = {(r.run.scene.name, r.run.solver): r for r in load_results(campaign, out)}
    wet = results["sec3_wet_bed_h1_4.5", "swe"]
    assert wet.errors.speed == pytest.approx(DamBreak(10.0, 4.5, 100.0).shock_speed, rel=2e-3)
    sph = results["sec3_wet_bed_h1_4.5", "sph"]
    assert sph.record.dof == 100 * 10 / 0.25 + 100 * 4.5 / 0.25  # h0 and h1 held as whole layers at dr = 0.5
    assert sph.record.notes["represented"]["h1"] == pytest.approx(4.5)
    # every declared check of the smoke campaign passes (`make test` runs the same through `dambreak check`)
    found = checks(list(results.values()))
    assert len(found) >= 4 and all(c.passed for c in found), [c.line() for c in found if not c.passed]
    assert main(["check", "smoke", "--store", str(out)]) == 0
    # and a second campaign run reuses all six
    assert all(o.cached for o in validate(campaign, out, progress=False))


def test_record_of_a_worker_that_could_not_run_says_why(tmp_path):
    """A run whose task raises in the cluster (here: its folder cannot be written) is recorded as failed
    with the exception, by the main process."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n')
    out = tmp_path / "runs"
    campaign = load_campaign(path)
    folder = campaign.runs[0].folder(out)
    folder.mkdir(parents=True)
    (folder / "log.txt").mkdir()  # the worker cannot open its log file
    [o] = validate(campaign, out, progress=False)
    assert o.record.status == "failed" and "failed in the cluster" in o.record.reason
    assert json.loads((folder / "run.json").read_text())["status"] == "failed"
    assert isinstance(o.run, Run)


def test_validate_runs_only_the_tiers_and_scenes_asked_for(tmp_path, capsys):
    """--tier and --scene restrict a sitting to those runs; an unknown one is refused, naming the file and what
    it holds."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n[tiers.b]\nswe = { dx = 0.02 }\n')
    out = tmp_path / "runs"
    assert main(["validate", str(path), "--out", str(out), "--store", str(out / "store"), "--tier", "b"]) == 0
    assert sorted(p.parts[-4] for p in (out / "store").rglob("run.json")) == ["b"]
    with pytest.raises(SystemExit, match=r"--tier c: .*camp.toml has no such tier \(its tiers: a, b\)"):
        main(["validate", str(path), "--out", str(out), "--tier", "c"])
    with pytest.raises(SystemExit, match=r"--scene other: .*has no such scene \(its scenes: tiny\)"):
        main(["validate", str(path), "--out", str(out), "--scene", "other"])


def test_a_small_sph_run_gets_one_thread_and_a_large_one_its_workers(tmp_path):
    """Below SERIAL_BELOW_PARTICLES an SPH run's second thread costs CPU time it does not save in wall time
    (comparisons.execution.run_threads); VOF keeps its ranks."""
    text = ('scenes = ["TINY"]\nsolvers = ["swe", "sph", "openfoam"]\n[tiers.small]\nsph = { dr = 0.02 }\n'
            'openfoam = { cell = 0.02 }\n[tiers.large]\nsph = { dr = 0.002 }\nopenfoam = { cell = 0.01 }\n')
    runs = {(r.tier, r.solver): r for r in load_campaign(write_campaign(tmp_path, text)).runs}
    small, large = runs["small", "sph"], runs["large", "sph"]
    particles = [REGISTRY["sph"].estimate(r.scene).dof for r in (small, large)]
    assert particles[0] < SERIAL_BELOW_PARTICLES < particles[1]
    assert (run_threads(small, 2), run_threads(large, 2), run_threads(runs["small", "openfoam"], 2)) == (1, 2, 2)
