"""The results store: run -> store -> report equals run -> report, entries valid by the code that made them,
budgeted campaigns that a later call completes, checksums, the size limit, and history."""
import json
import math
import shutil
from pathlib import Path

import pandas as pd
import pytest

from comparisons import contract, store
from comparisons.campaign import load_campaign
from comparisons.cli import main
from comparisons.contract import OutputError, RunRecord, code_version, read_run, write_run
from comparisons.execution import CostModel, status, store_run, validate
from comparisons.report import DATE_LINE, write_report
from test_campaign import write_campaign

CAMPAIGN = 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n'


def report_files(folder: Path) -> dict[str, bytes]:
    """A report's files, less its date line and the line naming where its entries were read from."""
    out = {}
    for p in sorted(folder.iterdir()):
        data = p.read_bytes()
        if p.suffix in (".md", ".html"):
            text = data.decode()
            for line in text.splitlines():
                if line.startswith(DATE_LINE) or "entries under" in line:
                    text = text.replace(line, "")
            text = text.replace(f"<p>{DATE_LINE}", "<p>")
            data = text.encode()
        if p.name == "runs.csv":
            data = pd.read_csv(p).drop(columns="folder").to_csv().encode()
        out[p.name] = data
    return out


def test_run_store_report_equals_run_report_and_a_fresh_copy_regenerates_it(smoke, tmp_path):
    """The report written from the store equals the one written from the runs folder, and one written from a
    copy of the store (a fresh clone) equals it but for the date line."""
    campaign, out, _ = smoke
    from_runs = write_report(campaign, out, tmp_path / "a").parent
    from_store = write_report(campaign, out / "store", tmp_path / "b").parent
    assert report_files(from_runs) == report_files(from_store)
    shutil.copytree(out / "store", tmp_path / "clone")
    again = write_report(campaign, tmp_path / "clone", tmp_path / "c").parent
    assert report_files(again) == report_files(from_store)
    md = [line for line in (again / "index.md").read_text().splitlines() if line != ""]
    assert sum(line.startswith(DATE_LINE) for line in md) == 1
    # the store holds what reports need and nothing more: no frames, checkpoints or cases
    names = {p.name for p in (out / "store").rglob("*") if p.is_file()}
    assert names <= {"run.json", "particles.npz", "history.json", *(f"{t}.csv" for t in contract.COLUMNS),
                     *(f"{t}.csv.gz" for t in contract.COLUMNS)}
    assert max(store.entry_size(p.parent) for p in (out / "store").rglob("run.json")) <= store.MAX_ENTRY_BYTES


def test_an_entry_is_valid_by_the_code_a_run_executes(tmp_path, monkeypatch):
    """A change to a module the SPH run imports makes its entries stale; a change to the report, a benchmark
    or a new backend module the run does not import keeps them current."""
    files = {str(p.relative_to(contract.ROOT)) for p in contract.code_files("sph")}
    assert {"sph/simulate.py", "sph/scheme.py", "comparisons/adapters/sph.py", "comparisons/runs.py"} <= files
    assert not files & {"sph/bench.py", "comparisons/report.py", "comparisons/metrics.py",
                        "comparisons/adapters/openfoam.py", "openfoam_cases/case.py"}
    for package in contract.PACKAGES:
        shutil.copytree(contract.ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(contract, "ROOT", tmp_path)
    before = contract.code_version("sph")
    (tmp_path / "comparisons" / "report.py").write_text("# changed\n")
    (tmp_path / "sph" / "bench.py").write_text("# changed\n")
    (tmp_path / "sph" / "cuda_backend.py").write_text("x = 1\n")
    assert contract.code_version("sph") == before
    with open(tmp_path / "sph" / "kernel.py", "a") as f:
        f.write("# a change the run executes\n")
    assert contract.code_version("sph") != before


def test_a_budget_stop_leaves_a_consistent_store_that_a_second_call_completes(tmp_path, capsys):
    """The store already holds an SPH run of another campaign that cost a day: the cost model fitted to it
    expects this campaign's SPH run to take far longer than a 60 s budget, so only the SWE run is run and
    stored; `status` names the SPH entry missing with its expected cost; a second call without a budget stores
    it; a third reuses both. Every entry reads back at each step."""
    path = write_campaign(tmp_path, CAMPAIGN)
    campaign = load_campaign(path)
    swe_run, sph_run = campaign.runs
    out, results = tmp_path / "runs", tmp_path / "store"
    costly = _record(sph_run, contract.code_version("sph"))
    costly.cpu_s, costly.dof, costly.steps = 86400.0, 400, 1600
    costly.scene_digest = "another-version"  # not this campaign's run (validate would copy that one)
    write_run(tmp_path / "costly", costly, {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
    store.put(tmp_path / "costly", results / "other" / "a" / "tiny" / "sph")
    model = CostModel.fitted(results, 0.05)
    assert model.cpu_seconds(sph_run) > 3600
    first = validate(campaign, out, results, progress=False, budget_s=60.0)
    assert [(o.run.solver, o.record is not None) for o in first] == [("swe", True), ("sph", False)]
    assert read_run(swe_run.folder(results))[0].status == "ok"
    assert not (sph_run.folder(results) / "run.json").exists() and not list(sph_run.folder(results).parent.glob(".*"))
    states = {s.run.solver: s for s in status(campaign, results, model)}
    assert states["swe"].state == "current" and states["sph"].state == "missing" and states["sph"].estimate_s > 3600
    assert main(["status", str(path), "--store", str(results)]) == 0
    assert "missing" in capsys.readouterr().out
    second = validate(campaign, out, results, progress=False)
    assert [o.cached for o in second] == [True, False] and second[1].record.status == "ok"
    assert all(o.cached for o in validate(campaign, out, results, progress=False))
    for run in campaign.runs:
        read_run(run.folder(results))


def test_the_sittings_a_campaign_needs_count_its_work_over_the_cores_and_its_longest_run():
    """Ten hour-long runs on 2 cores are 5 h of wall time: 2 sittings of 150 min; one run of 6 h alone needs 3
    sittings whatever the cores (a run resumes across calls but runs on one worker)."""
    from comparisons.execution import sittings_text
    assert sittings_text([3600.0] * 10, 2, 150) == "at least 2 sittings of 150 min on 2 cores"
    assert sittings_text([6 * 3600.0, 60.0], 16, 150) == "at least 3 sittings of 150 min on 16 cores"
    assert sittings_text([60.0], 1, 90) == "at least 1 sitting of 90 min on 1 core"
    # the same 6 h run on both of 2 cores (validate --jobs 1: VOF on 2 ranks) fills 2 sittings, not 3
    assert sittings_text([6 * 3600.0], 2, 150, per_run=2) == "at least 2 sittings of 150 min on 2 cores, 2 per run"
    # measured wall hours of runs that each held both cores (2 threads or ranks) count twice over the cores
    assert sittings_text([2 * 3600.0] * 3, 2, 150, held=[2, 2, 2]) == "at least 3 sittings of 150 min on 2 cores"
    assert sittings_text([2 * 3600.0] * 3, 2, 150) == "at least 2 sittings of 150 min on 2 cores"
    assert sittings_text([2 * 3600.0] * 3, 2, 150, held=[4, 4, 4]) == "at least 3 sittings of 150 min on 2 cores"


def test_a_budget_without_its_unit_is_refused_naming_the_value(tmp_path, capsys):
    """'--budget 162' meant as minutes was read as 162 s and deferred every long run: a bare number is refused, and
    the message names the value and the units it takes."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n')
    with pytest.raises(SystemExit) as stop:
        main(["validate", str(path), "--store", str(tmp_path / "store"), "--budget", "162"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--budget" in err and "'162'" in err and "162m" in err
    assert not (tmp_path / "store").exists()


def test_a_deadline_that_passes_while_runs_go_on_stops_the_call_cleanly(tmp_path, capsys):
    """A budget of 1 s, which the SWE run's estimate (a fraction of a second) fits, ends before the run does (the
    local cluster alone takes longer than that to start its worker processes): the call returns, naming the run
    stopped at the end of the budget, and exits 0 (a budget stop is not an error). The store holds no half entry:
    the worker may still have stored the run before the cluster closed, and then the entry reads back whole; a
    second call stores or reuses it."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n')
    campaign = load_campaign(path)
    out, results = tmp_path / "runs", tmp_path / "store"
    (run,) = campaign.runs
    assert main(["validate", str(path), "--store", str(results), "--out", str(out), "--budget", "1s"]) == 0
    assert "stopped at the end of the budget" in capsys.readouterr().out
    entry = run.folder(results)
    assert not entry.exists() or read_run(entry)[0].status == "ok"
    assert not (entry.parent.exists() and list(entry.parent.glob(".*")))  # no staging folder left
    second = validate(campaign, out, results, progress=False)
    assert second[0].record.status == "ok" and read_run(entry)[0].status == "ok"


def test_a_corrupt_or_edited_entry_is_refused(smoke, tmp_path):
    campaign, out, _ = smoke
    copy = tmp_path / "store"
    shutil.copytree(out / "store", copy)
    entry = copy / "smoke" / "h0_20" / "sec3_wet_bed_h1_4.5" / "sph"
    read_run(entry)
    for name in ("particles.npz", "fronts.csv"):
        good = (entry / name).read_bytes()
        (entry / name).write_bytes(good[:-10])
        with pytest.raises(OutputError, match="checksum|missing"):
            read_run(entry)
        (entry / name).write_bytes(good)
    record = json.loads((entry / "run.json").read_text())
    (entry / "run.json").write_text(json.dumps({**record, "cpu_s": 1.0}))
    with pytest.raises(OutputError, match="digest"):
        read_run(entry)
    md = (write_report(campaign, copy, tmp_path / "r").parent / "index.md").read_text()
    assert "## Folders not read" in md and "sec3_wet_bed_h1_4.5/sph" in md


def _record(run, version: str, status="ok") -> RunRecord:
    return RunRecord(scene=run.scene.name, scene_file=str(run.scene.path), scene_digest=run.scene.digest(run.solver),
                     solver=run.solver, status=status, code_version=version, cpu_s=2.0, dof=10, steps=5,
                     machine={"cpu": "test", "calibration_s": 0.5})


def test_the_size_limit_holds_and_a_refused_entry_keeps_the_old_one(tmp_path, monkeypatch):
    path = write_campaign(tmp_path, CAMPAIGN)
    run = load_campaign(path).runs[0]
    source, entry = tmp_path / "run", run.folder(tmp_path / "store")
    write_run(source, _record(run, "v1"), {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
    store.put(source, entry)
    kept = {p.name: p.read_bytes() for p in entry.iterdir()}
    write_run(source, _record(run, "v2"), {"fronts": {"t": list(range(100_000)), "x_front": [0.5] * 100_000}})
    monkeypatch.setattr(store, "MAX_ENTRY_BYTES", 100_000)
    with pytest.raises(store.StoreError, match="at most"):
        store.put(source, entry)
    assert {p.name: p.read_bytes() for p in entry.iterdir()} == kept
    assert [p.name for p in entry.parent.iterdir()] == [entry.name]  # no temporary folder left


def test_history_keeps_the_numbers_of_results_by_other_code(tmp_path):
    """An entry made by old code, replaced by a run of the current code: the new entry's history holds the old
    result's code version, cost (seconds and calibrated units) and front-speed error, and the report shows both."""
    path = write_campaign(tmp_path, CAMPAIGN)
    campaign = load_campaign(path)
    results = tmp_path / "store"
    validate(campaign, tmp_path / "runs", results, progress=False)
    sph = next(r for r in campaign.runs if r.solver == "sph")
    entry = sph.folder(results)
    old = tmp_path / "old"
    shutil.copytree(entry, old)
    record = json.loads((old / "run.json").read_text())
    write_run(old, RunRecord(**{**record, "code_version": "0.0.1+sph-old", "files": {}, "artifacts": {},
                                "digest": "", "cpu_s": 99.0}),
              {"fronts": pd.read_csv(old / "fronts.csv").to_dict("list")})
    store.put(old, entry)
    assert store_run(sph, sph.folder(tmp_path / "runs"), entry) == ""
    [earlier] = store.read_history(entry)
    assert earlier["code_version"] == "0.0.1+sph-old" and earlier["cpu_s"] == 99.0
    assert earlier["calibrated_cost"] == pytest.approx(99.0 / record["machine"]["calibration_s"])
    assert earlier["front_speed_rel_error"] is not None
    from comparisons.check import checks
    from comparisons.results import load_results
    [check] = [c for c in checks(load_results(campaign, results)) if c.solver == "sph"]
    assert f"from {earlier['front_speed_rel_error']:.4g} with code 0.0.1+sph-old" in check.line()
    html = write_report(campaign, results, tmp_path / "r")
    history = pd.read_csv(html.parent / "history.csv")
    assert list(history.result) == ["current", "earlier"] and history.code_version.iloc[1] == "0.0.1+sph-old"


def test_the_cost_model_takes_a_scene_s_measured_bias_from_its_stored_runs(tmp_path):
    """The store-wide fit predicts from the adapter's work estimate; a campaign whose stored run of a scene at one
    spacing cost 8 times the first fit's figure has that entry predicted at its measured cost and its other
    spacing scaled by the same factor against the fit (now over both stored runs)."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\nper_h0 = 10\n'
                          '[tiers.b]\nper_h0 = 20\n')
    campaign = load_campaign(path)
    coarse, fine = (r for r in campaign.runs if r.solver == "sph")
    results = tmp_path / "store"
    other = _record(coarse, "v0")  # calibrated cost 2.0 / 0.5 = 4 units for 4 units of work
    other.dof, other.steps = 2, 2
    write_run(tmp_path / "other", other, {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
    store.put(tmp_path / "other", results / "other" / "a" / "tiny" / "sph")
    model = CostModel.fitted(results, 0.5)
    plain = model.cpu_seconds(coarse), model.cpu_seconds(fine)
    mine = _record(coarse, "v0")
    mine.cpu_s = 8 * plain[0]  # at calibration 0.5, as this machine: 8 times the fit's CPU seconds
    write_run(tmp_path / "mine", mine, {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
    store.put(tmp_path / "mine", coarse.folder(results))
    scaled = CostModel.fitted(results, 0.5).scaled(campaign, results)
    assert scaled.cpu_seconds(coarse) == pytest.approx(mine.cpu_s, rel=1e-9)
    refit = CostModel.fitted(results, 0.5)  # now fitted to both stored runs
    assert scaled.cpu_seconds(fine) / scaled.cpu_seconds(coarse) == pytest.approx(
        refit.cpu_seconds(fine) / refit.cpu_seconds(coarse), rel=1e-9)
    assert scaled.scale[fine.label][0] == pytest.approx(mine.cpu_s / refit.cpu_seconds(coarse), rel=1e-9)
    assert scaled.scale[fine.label][1] == coarse.label and "2 runs scaled" in scaled.basis("sph")


def test_the_cost_model_follows_a_scene_s_own_cost_law_and_lends_it_to_scenes_without_one(tmp_path):
    """The store-wide fit mixes scenes of every size (measured: SPH cost ~ work^0.39 across the store, section 5's
    own runs ~ work^0.89): a scene stored at LAW_MIN_RUNS spacings of LAW_MIN_CPU_S or more has its next predicted on
    its own law (here cost ~ work^1.5). A scene with two such runs has no law of its own (two fit any exponent: here
    2.5, as one slow run makes it) and one whose stored runs are all shorter has none either (here 1.2 times the
    cost for 8 times the work: VOF's small runs put their finer levels at 0.3-0.5 of their cost so): each borrows
    the median exponent of the scenes that have theirs."""
    from comparisons.adapters import REGISTRY
    from comparisons.execution import LAW_MIN_CPU_S
    from test_campaign import TINY
    scenes = ["TINY"]
    for name in ("pair", "brief"):
        (tmp_path / f"{name}.toml").write_text(TINY.replace('name = "tiny"', f'name = "{name}"'))
        scenes.append(str(tmp_path / f"{name}.toml"))
    path = write_campaign(tmp_path, f"scenes = {json.dumps(scenes)}\nsolvers = [\"swe\", \"sph\"]\n"
                          "[tiers.a]\nper_h0 = 10\n[tiers.b]\nper_h0 = 20\n[tiers.c]\nper_h0 = 40\n"
                          "[tiers.d]\nper_h0 = 80\n")
    runs = {(r.scene.name, r.tier): r for r in load_campaign(path).runs if r.solver == "sph"}
    work = {key: REGISTRY["sph"].estimate(r.scene) for key, r in runs.items()}
    w = {key: e.dof * e.steps for key, e in work.items()}
    first = 2 * LAW_MIN_CPU_S

    def law(scene, tier, e, at="a", cost=first):
        return cost * (w[scene, tier] / w[scene, at]) ** e
    stored = {("tiny", "a"): first, ("tiny", "b"): law("tiny", "b", 1.5), ("tiny", "c"): law("tiny", "c", 1.5),
              ("pair", "a"): first, ("pair", "b"): law("pair", "b", 2.5),
              ("brief", "a"): first / 10, ("brief", "b"): first / 10 * 1.2}
    results = tmp_path / "store"
    for key, cpu in stored.items():
        record = _record(runs[key], "v0")
        record.cpu_s, record.dof, record.steps = cpu, int(work[key].dof), round(work[key].steps)
        write_run(tmp_path / "src" / "_".join(key), record, {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
        store.put(tmp_path / "src" / "_".join(key), runs[key].folder(results))
    model = CostModel.fitted(results, 0.5)
    assert model.fits["sph"][1] != pytest.approx(1.5, abs=0.1)  # the store-wide exponent is another
    scaled = model.scaled(load_campaign(path), results)
    for key, cpu in stored.items():
        assert scaled.cpu_seconds(runs[key]) == pytest.approx(cpu, rel=1e-9)
    for scene, tier in (("tiny", "d"), ("pair", "c"), ("brief", "c")):
        below = chr(ord(tier) - 1)
        assert scaled.cpu_seconds(runs[scene, tier]) == pytest.approx(
            law(scene, tier, 1.5, below, stored[scene, below]), rel=1e-9)
    assert "the scene's exponent 1.50" in scaled.scale[runs["tiny", "d"].label][1]
    for scene in ("pair", "brief"):
        assert "the median scene's exponent 1.50" in scaled.scale[runs[scene, "c"].label][1]


def test_the_store_wide_exponent_is_fitted_only_over_runs_apart_in_work_and_stays_bounded(tmp_path):
    """Two stored runs 1 % apart in work whose CPU times differ fourfold (timing noise) set no exponent: b = 1
    through their geometric mean; runs far apart in work whose cost falls with it are held to b >= 0. Either way a
    run 10^6 times larger is predicted a finite cost, not an overflow."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n[tiers.b]\nper_h0 = 40\n'
                          '[tiers.c]\nper_h0 = 80\n')
    runs = [r for r in load_campaign(path).runs if r.solver == "sph"]
    for case, points in {"near": [(1000, 1.0), (1010, 4.0)], "falling": [(1000, 4.0), (100_000, 1.0)]}.items():
        results = tmp_path / case
        for run, (dof, cpu) in zip(runs, points):
            record = _record(run, "v0")
            record.dof, record.steps, record.cpu_s = dof, 1, cpu
            write_run(tmp_path / case / "src" / run.tier, record, {"fronts": {"t": [0.0, 1.0], "x_front": [0.5, 0.6]}})
            store.put(tmp_path / case / "src" / run.tier, run.folder(results / "store"))
        c, b, n = CostModel.fitted(results / "store", 0.5).fits["sph"]
        assert n == 2 and math.isfinite(c * 1e9 ** b)
        if case == "near":  # calibrated costs 2 and 8 units: b = 1 through their geometric mean, 4 units at ~1005
            assert b == 1.0 and c * 1005 == pytest.approx(4.0, rel=0.01)
        else:
            assert b == 0.0 and c == pytest.approx(4.0, rel=1e-9)  # geometric mean of 8 and 2 calibrated units


def test_a_run_another_campaign_made_is_copied_not_run(smoke, tmp_path):
    """A campaign with the smoke campaign's scenes and tiers under another name: `status` finds every entry in the
    smoke campaign's (expected cost 0), and `validate` copies them, the same tables and costs, running nothing;
    the cost model counts each copied run once."""
    campaign, out, _ = smoke
    results = tmp_path / "store"
    shutil.copytree(out / "store", results)
    copy = tmp_path / "copycat.toml"
    copy.write_text(campaign.path.read_text())
    twin = load_campaign(copy)
    model = CostModel.fitted(results, 0.05)
    states = status(twin, results, model)
    assert {s.state for s in states} == {"missing"} and {s.estimate_s for s in states} == {0.0}
    assert all("copies it from smoke/" in s.detail for s in states)
    outcomes = validate(twin, tmp_path / "runs", results, progress=False)
    assert all(o.cached and o.record.status == "ok" for o in outcomes) and len(outcomes) == len(campaign.runs)
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").rglob("run.json"))
    for o in outcomes:
        mine, _ = read_run(o.run.folder(results))
        theirs, _ = read_run(results / "smoke" / o.run.tier / o.run.scene.name / o.run.solver)
        assert (mine.files, mine.cpu_s, mine.scene_digest) == (theirs.files, theirs.cpu_s, theirs.scene_digest)
    assert {s.state for s in status(twin, results, model)} == {"current"}
    assert CostModel.fitted(results, 0.05).fits == model.fits  # the copies are the same runs: the same points


def test_a_run_whose_storing_fails_keeps_its_folder_and_is_stored_by_the_next_call(tmp_path, monkeypatch):
    """An error while storing (here: any exception from store_run) is said, not raised; the finished run folder
    stays whole, and the next call stores it without running it again (the same record, the same CPU seconds)."""
    from comparisons import execution
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN))
    sph = next(r for r in campaign.runs if r.solver == "sph")
    out, results = tmp_path / "runs", tmp_path / "store"

    def broken(*args):
        raise ImportError("a module changed under the worker")
    monkeypatch.setattr(execution, "store_run", broken)
    record, reused, problem = execution.execute(sph, out, results, 1, "key")
    assert record.status == "ok" and not reused and "ImportError" in problem and "is kept" in problem
    assert read_run(sph.folder(out))[0].cpu_s == record.cpu_s and not sph.folder(results).exists()
    monkeypatch.undo()
    again, reused, problem = execution.execute(sph, out, results, 1, "key", version=code_version("sph"))
    assert (again.cpu_s, again.digest, reused, problem) == (record.cpu_s, record.digest, False, "")
    assert read_run(sph.folder(results))[0].cpu_s == record.cpu_s


def test_a_worker_runs_nothing_once_its_solvers_code_changed_since_the_call_began(tmp_path):
    """The call's code version of the solver is not the working tree's any more (an edit while the campaign ran):
    the worker's modules are the old ones, so the run is not started and its runs folder not even made, rather
    than recording the new version over the old code."""
    from comparisons import execution
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN))
    sph = next(r for r in campaign.runs if r.solver == "sph")
    then = code_version("sph").rsplit("-", 1)[0] + "-000000000000"
    record, reused, problem = execution.execute(sph, tmp_path / "runs", tmp_path / "store", 1, "key", version=then)
    assert (record, reused) == (None, False) and then in problem and code_version("sph") in problem
    assert not (tmp_path / "runs").exists() and not (tmp_path / "store").exists()
