"""Parked runs (comparisons.parking): a VOF run stopped on one machine, parked in the store, resumes on a fresh
runs folder to the same tables as a resume on the machine that stopped it; a parked state is used only by the
code and scene that made it, refused above its size limit, and removed once the run's entry is stored."""
import json
import os
import shutil
import signal
import subprocess
import sys
import tarfile
import time

import numpy as np
import pandas as pd
import pytest

from comparisons import parking
from comparisons.campaign import load_campaign
from comparisons.cli import main
from comparisons.contract import read_run, write_run
from comparisons.execution import CostModel, _unfinished, left_share, validate
from conftest import HAVE_FOAM, NO_FOAM
from test_campaign import TINY, write_campaign

WET = TINY.replace('name = "tiny"', 'name = "tiny_wet"').replace(
    'end_time = 0.3\ntimes = [0.3]\nquantities = ["profile", "front"]',
    'end_time = 0.6\ntimes = [0.2, 0.4, 0.6]\nfront_samples = 13\n'
    'quantities = ["profile", "front", "interface", "velocity"]') + "[interface]\nsmoothing = 0.04\n[openfoam]\ncell = 0.02\n"
CAMPAIGN = 'scenes = ["TINY"]\nsolvers = ["swe", "openfoam"]\n[tiers.a]\n'
STOP = 0.3  # the stopped run's last write: after the first output time, between two others


def _tables(entry):
    return {name: pd.DataFrame(cols) for name, cols in read_run(entry)[1].items()}


def _stopped_at(run, whole, stopped) -> dict[str, float]:
    """Copy the finished VOF run `whole` to `stopped` as a budget leaves it at STOP: the writes after it gone, its
    record that of a run stopped from outside. Returns the finished run's writes (name: time)."""
    shutil.copytree(whole, stopped)
    writes = {d.name: float(d.name) for d in (stopped / "case").iterdir() if d.name.replace(".", "").isdigit()}
    for name, t in writes.items():
        if t > STOP + 1e-9:
            shutil.rmtree(stopped / "case" / name)
    write_run(stopped, _unfinished(run, "did not finish: stopped by the test"), {})
    return writes


@pytest.fixture(scope="module")
def wet(tmp_path_factory):
    """(campaign, its VOF run, the folder holding `whole`, the run uninterrupted, with its store `whole_store`, and
    `here_store`: the entry of the same run stopped at STOP and resumed in its own runs folder `here`)."""
    if not HAVE_FOAM:
        pytest.skip(NO_FOAM)
    root = tmp_path_factory.mktemp("wet")
    campaign = load_campaign(write_campaign(root, CAMPAIGN, scene=WET))
    run = next(r for r in campaign.runs if r.solver == "openfoam")
    whole = validate(campaign, root / "whole", root / "whole_store", jobs=2, progress=False)
    assert all(o.record.status == "ok" for o in whole)
    _stopped_at(run, run.folder(root / "whole"), run.folder(root / "here"))
    validate(campaign, root / "here", root / "here_store", jobs=2, progress=False)
    return campaign, run, root


def test_a_parked_vof_run_resumes_elsewhere_to_the_tables_of_a_resume_where_it_stopped(wet, tmp_path):
    campaign, run, root = wet
    stopped = run.folder(tmp_path / "stopped")
    writes = _stopped_at(run, run.folder(root / "whole"), stopped)
    before = sum(p.stat().st_size for p in stopped.rglob("*") if p.is_file())

    store = tmp_path / "store"
    said = parking.park(run, stopped, store)
    archive, meta = parking.parked_paths(run, store)
    assert said.startswith("parked at 50% done") and archive.is_file(), said
    info = json.loads(meta.read_text())
    assert info["done_share"] == pytest.approx(STOP / 0.6) and info["bytes"] == archive.stat().st_size
    # kept: the time 0 and the restart write; the 5 writes between them (the output time 0.2 s one of them) are rows
    with tarfile.open(archive) as tar:
        names = tar.getnames()
    kept = {n.split("/")[1] for n in names if n.startswith("case/") and n.split("/")[1].replace(".", "").isdigit()}
    assert kept == {"0", "0.3"} and sum(t < STOP + 1e-9 for t in writes.values()) == 7
    assert archive.stat().st_size < 0.25 * before
    assert left_share(run, tmp_path / "elsewhere", store) == pytest.approx(1 - STOP / 0.6)
    assert parking.parked_state(run, store, frozenset({"another version"})) is None

    validate(campaign, tmp_path / "elsewhere", store, jobs=2, progress=False)
    for entry in (run.folder(root / "here_store"), run.folder(store)):
        record = read_run(entry)[0]
        assert record.status == "ok" and record.notes["resumed_at"] == [STOP]
        assert record.notes["writes"] == len(writes) == 13  # 0 and one per front sample
    a, b = _tables(run.folder(root / "here_store")), _tables(run.folder(store))
    assert sorted(a) == sorted(b) and {"fronts", "profiles", "share", "velocity"} <= set(a)
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True)
    assert not archive.exists() and not meta.exists()  # the entry supersedes the parked state
    # and both agree with the run that never stopped to the digits a restart reads
    ref = _tables(run.folder(root / "whole_store"))
    np.testing.assert_allclose(b["fronts"]["x_front"], ref["fronts"]["x_front"], atol=0.02)  # one cell
    np.testing.assert_allclose(b["profiles"]["eta"], ref["profiles"]["eta"], atol=1e-6)



def test_a_resumable_state_whose_record_was_edited_is_refused_not_overwritten(wet, tmp_path, capsys):
    """A stopped VOF run whose run.json was edited by hand (its digest no longer matches) would be read as no run:
    validate would start afresh over the case and park would pass it by. Both refuse, exit 2 and name the file;
    run.json and the case's last write stay as they were."""
    campaign, run, root = wet
    out, store = tmp_path / "runs", tmp_path / "store"
    stopped = run.folder(out)
    _stopped_at(run, run.folder(root / "whole"), stopped)
    record = json.loads((stopped / "run.json").read_text())
    (stopped / "run.json").write_text(json.dumps({**record, "reason": "did not finish: edited by hand"}))
    edited = (stopped / "run.json").read_bytes()
    for command in ("validate", "park"):
        assert main([command, str(campaign.path), "--out", str(out), "--store", str(store)]) == 2
        said = capsys.readouterr().err
        assert f"{stopped / 'run.json'}: its content differs from its digest" in said and "move the folder" in said
        assert (stopped / "run.json").read_bytes() == edited and (stopped / "case" / f"{STOP:g}").is_dir()
    assert not run.folder(store).exists()

def test_a_decomposed_vof_run_parks_as_one_rank_and_resumes_to_the_tables_of_the_serial_resume(wet, tmp_path):
    """The same stopped run decomposed over 2 ranks (real decomposePar of its writes; the case folder then holds
    only the time 0, as a decomposed run's does until it ends) parks as the run on one rank: the archive holds the
    time 0 and the restart write in the case folder and no rank's folder, and the rows of the writes brought back
    from the ranks; resumed on one rank on a fresh runs folder, its tables equal those of the serial stopped run
    resumed, exactly (a decomposition and reconstruction give back the fields to the digits written)."""
    from openfoam_cases.case import write_decomposition
    from openfoam_cases.runner import case_digest, foam_environment, on_ranks
    from comparisons.adapters.openfoam import make_case
    campaign, run, root = wet
    decomposed = run.folder(tmp_path / "decomposed")
    _stopped_at(run, run.folder(root / "whole"), decomposed)
    case, folder = on_ranks(make_case(run.scene), 2), decomposed / "case"
    write_decomposition(case, folder)
    subprocess.run(["decomposePar", "-force", "-time", f":{STOP}"], cwd=folder, env=foam_environment(), check=True,
                   stdout=subprocess.DEVNULL)
    for d in folder.iterdir():
        if d.is_dir() and d.name.replace(".", "").isdigit() and d.name != "0":
            for rank in ("processor0", "processor1"):  # decomposePar links uniform/ to the case's; interFoam's
                (folder / rank / d.name / "uniform").unlink()  # ranks each write their own
                shutil.copytree(d / "uniform", folder / rank / d.name / "uniform")
            shutil.rmtree(d)
    progress = json.loads((folder / "progress.json").read_text())
    (folder / "progress.json").write_text(json.dumps({**progress, "ranks": 2, "case": case_digest(case)}))

    store = tmp_path / "store"
    said = parking.park(run, decomposed, store)
    assert said.startswith("parked at 50% done"), said
    with tarfile.open(parking.parked_paths(run, store)[0]) as tar:
        names = tar.getnames()
    assert {n.split("/")[1] for n in names if n.startswith("case/") and n.split("/")[1][0].isdigit()} == {"0", "0.3"}
    assert not [n for n in names if "processor" in n or "reconstructed" in n]
    assert (folder / "processor1" / "0.3").is_dir()  # the stopped run itself is left as it was
    validate(campaign, tmp_path / "elsewhere", store, jobs=2, progress=False)
    record = read_run(run.folder(store))[0]
    assert record.status == "ok" and record.notes["resumed_at"] == [STOP] and record.notes["ranks"] == 1
    a, b = _tables(run.folder(root / "here_store")), _tables(run.folder(store))
    assert sorted(a) == sorted(b)
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True)


@pytest.mark.skipif(not HAVE_FOAM, reason=NO_FOAM)
def test_parking_refuses_a_state_over_its_limit_and_what_holds_no_stopped_run(tmp_path, monkeypatch, capsys):
    """Over MAX_PARKED_BYTES nothing is written to the store and the runs folder stays; a finished run is not
    parked; `dambreak park` says both and exits 1 when a stopped run could not be parked."""
    path = write_campaign(tmp_path, CAMPAIGN, scene=WET)
    campaign = load_campaign(path)
    run = next(r for r in campaign.runs if r.solver == "openfoam")
    out, store = tmp_path / "runs", tmp_path / "store"
    validate(campaign, out, store, jobs=2, progress=False)
    assert parking.park(run, run.folder(out), store).startswith("not parked: ")  # it finished
    write_run(run.folder(out), _unfinished(run, "did not finish: stopped by the test"), {})
    monkeypatch.setattr(parking, "MAX_PARKED_BYTES", 1000)
    assert main(["park", str(path), "--out", str(out), "--store", str(store)]) == 1
    said = capsys.readouterr().out
    assert "more than the store's 0.000953674 MiB per parked run" in said and str(run.folder(out)) in said
    assert not (store / parking.PARKED).exists() and (run.folder(out) / "case" / "0.6").is_dir()


@pytest.mark.skipif(not HAVE_FOAM, reason=NO_FOAM)
def test_a_run_the_budget_stops_is_parked_and_a_fresh_runs_folder_finishes_it(tmp_path, monkeypatch):
    """A VOF run that outlasts a 20 s budget (the cost model, made to expect 1 s, lets it start) is stopped and
    parked by the same call, at the share its last complete write reached; a call on a fresh runs folder resumes
    it from there, to the end, and stores it."""
    monkeypatch.setattr(CostModel, "cpu_seconds", lambda self, run: 1.0)
    # 6 s on 1 cm cells: about eight times the 2 cm run's cost, which an idle machine finished within the budget
    long = WET.replace("end_time = 0.6", "end_time = 6.0").replace("front_samples = 13", "front_samples = 121") \
        .replace("cell = 0.02", "cell = 0.01")
    campaign = load_campaign(write_campaign(tmp_path, CAMPAIGN, scene=long.replace("times = [0.2, 0.4, 0.6]",
                                                                                  "times = [2.0, 4.0, 6.0]")))
    run = next(r for r in campaign.runs if r.solver == "openfoam")
    store = tmp_path / "store"
    first = validate(campaign, tmp_path / "here", store, jobs=2, progress=False, budget_s=20.0)
    stopped = next(o for o in first if o.run.solver == "openfoam")
    assert stopped.record is None and "stopped at the end of the budget; parked at" in stopped.store_problem
    info = parking.parked_state(run, store)
    assert 0 < info["done_share"] < 1
    second = validate(campaign, tmp_path / "elsewhere", store, jobs=2, progress=False)
    record = next(o.record for o in second if o.run.solver == "openfoam")
    assert record.status == "ok" and record.notes["resumed_at"] == [pytest.approx(6.0 * info["done_share"])]
    assert record.notes["writes"] == 121 and parking.parked_state(run, store) is None


SPH_WET = WET.replace("dr = 0.02", "dr = 0.01\ncheckpoint_every_s = 1e-9\nvtk = false").replace(
    "times = [0.2, 0.4, 0.6]", "times = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]\nfigure_times = [0.2, 0.6]\nfield_times = [0.2]")


def test_a_parked_sph_run_keeps_its_checkpoint_and_the_rows_of_its_frames_and_resumes_to_the_same_tables(tmp_path):
    """An SPH run stopped (SIGTERM) once its third frame is written, parked: the archive holds its checkpoint and the rows
    and figure particles of the frames it counts, no frame; resumed on a fresh runs folder, its tables and figure
    particles equal those of a resume in the folder that stopped, bit for bit."""
    campaign = load_campaign(write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n',
                                            scene=SPH_WET))
    run = next(r for r in campaign.runs if r.solver == "sph")
    scene_file = tmp_path / "tiny.toml"
    out = tmp_path / "single"
    proc = subprocess.Popen([sys.executable, "-m", "comparisons.cli", "run", str(scene_file), "--solver", "sph",
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, NUMBA_NUM_THREADS="1"))
    single = out / "tiny_wet" / "sph"
    deadline = time.time() + 300
    while not (single / "frames" / "frame_0002.npz").exists() and time.time() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in json.loads((single / "run.json").read_text())["reason"]
    stopped = run.folder(tmp_path / "here")
    shutil.copytree(single, stopped)
    store = tmp_path / "store"
    said = parking.park(run, stopped, store)
    archive, meta = parking.parked_paths(run, store)
    assert said.startswith("parked at"), said
    with tarfile.open(archive) as tar:
        names = set(tar.getnames())
    assert "checkpoint.npz" in names and not any(n.startswith("frames") for n in names)
    rows = parking_rows(archive, tmp_path / "unpacked")
    counted = len(np.load(stopped / "checkpoint.npz")["frame_times"])
    # the checkpoint at a front sample after the second frame (every sample checkpoints) at least; the third frame
    # may be newer than the last checkpoint, and is then written again by the resume
    assert counted >= 2 and sorted(k for k in rows if k.startswith("frame")) == [f"frame {i}" for i in range(counted)]
    assert sorted(k for k in rows if k.startswith("figure")) == ["figure 1"]  # 0.2 s; 0.6 s is still to come

    here = validate(campaign, tmp_path / "here", tmp_path / "here_store", jobs=2, progress=False)
    elsewhere = validate(campaign, tmp_path / "elsewhere", store, jobs=2, progress=False)
    for outcomes in (here, elsewhere):
        record = next(o.record for o in outcomes if o.run.solver == "sph")
        assert record.status == "ok" and record.notes["segments"] == 2
    a, b = _tables(run.folder(tmp_path / "here_store")), _tables(run.folder(store))
    assert sorted(a) == sorted(b) and {"fronts", "profiles", "share", "velocity", "field"} <= set(a)
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True)
    figures = [np.load(run.folder(s) / "particles.npz") for s in (tmp_path / "here_store", store)]
    assert figures[0].files == figures[1].files and list(figures[0]["t"]) == [0.2, 0.6]
    for key in figures[0].files:
        np.testing.assert_array_equal(figures[0][key], figures[1][key])
    assert not archive.exists() and not meta.exists()


def parking_rows(archive, into):
    """The parked rows of an archive, unpacked into `into`."""
    from comparisons.adapters.parked import PARKED_ROWS, load_rows
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return load_rows(into / PARKED_ROWS)
