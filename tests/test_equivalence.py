"""Declaring new solver code equivalent (comparisons.equivalence): the evidence reruns and is compared checksum by
checksum; identical results keep the old entries current in every campaign, one changed number declares nothing."""
import json
import os
import shutil
import subprocess
import sys

import pytest

from comparisons import equivalence, store
from comparisons.build import build, build_of
from comparisons.campaign import load_campaign
from comparisons.contract import PACKAGES, ROOT, read_run, write_run
from comparisons.execution import CostModel, status, validate
from comparisons.store import accepted_versions
from test_campaign import write_campaign

EVIDENCE = 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n'
SWE_EVIDENCE = 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\n'


def test_accepted_versions_follow_a_chain_of_declarations_either_way(tmp_path):
    """Same results are an equivalence: v5, declared the same as v1 (the evidence's version) after v2 and v3
    were, accepts their entries too (a refactor's runs made since the first declaration stay current)."""
    (tmp_path / store.EQUIVALENCES).write_text(json.dumps([
        {"solver": "sph", "version": "v2", "same_as": "v1"}, {"solver": "sph", "version": "v3", "same_as": "v2"},
        {"solver": "openfoam", "version": "v4", "same_as": "v3"}, {"solver": "sph", "version": "v5", "same_as": "v1"}]))
    assert accepted_versions(tmp_path, "sph", "v3") == {"v1", "v2", "v3", "v5"}
    assert accepted_versions(tmp_path, "sph", "v5") == {"v1", "v2", "v3", "v5"}
    assert accepted_versions(tmp_path, "sph", "v6") == {"v6"}
    assert accepted_versions(tmp_path, "openfoam", "v4") == {"v3", "v4"}
    assert accepted_versions(tmp_path / "nowhere", "sph", "v3") == {"v3"}


def _old_code(tmp_path, name="old_code"):
    """The code that made the test's entries: this tree's packages, as `git archive` exports a commit of them."""
    code = tmp_path / name
    for package in PACKAGES:
        shutil.copytree(ROOT / package, code / package, ignore=shutil.ignore_patterns("__pycache__"))
    return code


def test_the_evidence_reruns_beside_the_old_code_run_here_and_a_changed_number_declares_nothing(tmp_path,
                                                                                              monkeypatch):
    """The old code's tree runs the evidence here first, then the working tree's code does, each from an empty
    Numba cache: identical tables declare the new version the same as the old one, whatever the stored entry's last
    digits (a micrometre off here, as another build's are). Old code that is not the stored evidence's version is
    refused; old code the store was told is the same but whose rarefaction is 1e-6 deeper declares nothing."""
    path = write_campaign(tmp_path, SWE_EVIDENCE, name="evidence")
    campaign = load_campaign(path)
    results, out = tmp_path / "results", tmp_path / "runs"
    validate(campaign, out, results, progress=False)
    [run] = campaign.runs
    old, tables = read_run(run.folder(results))
    assert build_of(old.machine) == build()
    same, lines = equivalence.declare("swe", results, out, str(path), progress=False)
    assert same and lines == [f"a/tiny/swe: made by {old.code_version}, already current"]
    assert not (results / store.EQUIVALENCES).exists()

    fronts = tables["fronts"].to_dict("list")
    fronts["x_front"][-1] += 1e-6
    write_run(tmp_path / "elsewhere", old, {**{k: v.to_dict("list") for k, v in tables.items()}, "fronts": fronts})
    shutil.rmtree(run.folder(results))
    store.put(tmp_path / "elsewhere", run.folder(results))
    monkeypatch.setattr(equivalence, "code_version", lambda solver: "refactored")
    same, lines = equivalence.declare("swe", results, out, str(path), progress=False, baseline_code=_old_code(tmp_path))
    assert same and lines[1:] == ["a/tiny/swe: identical"] and old.code_version in lines[0]
    for side in ("baseline", "rerun"):
        assert (out / f"evidence-{side}" / "store" / "evidence" / "a" / "tiny" / "swe" / "run.json").exists()
        assert (out / f"evidence-{side}" / equivalence.NUMBA_CACHE).is_dir()
    assert accepted_versions(results, "swe", "refactored") == {"refactored", old.code_version}
    [declared] = json.loads((results / store.EQUIVALENCES).read_text())
    assert (declared["version"], declared["same_as"], declared["runs"], declared["build"]) == (
        "refactored", old.code_version, ["a/tiny/swe"], build())

    moved = _old_code(tmp_path, "moved_code")
    source = moved / "swe" / "dambreak.py"
    text = source.read_text()
    assert "c_fan**2 / self.g," in text  # the depth in the rarefaction fan
    source.write_text(text.replace("c_fan**2 / self.g,", "c_fan**2 / self.g * (1 + 1e-6),"))
    monkeypatch.setattr(equivalence, "code_version", lambda solver: "changed")
    with pytest.raises(equivalence.EquivalenceError, match="which the store does not hold"):
        equivalence.declare("swe", results, out, str(path), progress=False, baseline_code=moved)
    moved_version = subprocess.run([sys.executable, "-c", "from comparisons.contract import code_version; "
                                    "print(code_version('swe'))"], cwd=moved, capture_output=True, text=True,
                                   env={**os.environ, "PYTHONPATH": str(moved)}, check=True).stdout.strip()
    (results / store.EQUIVALENCES).write_text(json.dumps([declared, {**declared, "version": moved_version}]))
    same, lines = equivalence.declare("swe", results, out, str(path), progress=False, baseline_code=moved)
    assert not same and len(lines) == 2 and lines[1].startswith("a/tiny/swe: differs in profiles.csv")
    assert len(json.loads((results / store.EQUIVALENCES).read_text())) == 2


def test_an_entry_of_an_equivalent_version_is_current(tmp_path):
    """status and validate take an entry made by a declared-equivalent version as current and run nothing."""
    path = write_campaign(tmp_path, EVIDENCE)
    campaign = load_campaign(path)
    results = tmp_path / "results"
    validate(campaign, tmp_path / "runs", results, progress=False)
    sph = next(r for r in campaign.runs if r.solver == "sph")
    record, tables = read_run(sph.folder(results))
    record.code_version = "0+older"  # as if an older code had made it
    write_run(tmp_path / "older", record, {k: v.to_dict("list") for k, v in tables.items()})
    shutil.rmtree(sph.folder(results))
    store.put(tmp_path / "older", sph.folder(results))
    model = CostModel.fitted(results, 0.05)
    assert {s.run.solver: s.state for s in status(campaign, results, model)}["sph"] == "stale"
    now = equivalence.code_version("sph")
    (results / store.EQUIVALENCES).write_text(json.dumps([{"solver": "sph", "version": now, "same_as": "0+older"}]))
    assert {s.state for s in status(campaign, results, model)} == {"current"}
    outcomes = validate(campaign, tmp_path / "runs2", results, progress=False)
    assert all(o.cached for o in outcomes) and not (tmp_path / "runs2").exists()


def test_evidence_with_compressed_tables_compares_as_stored(tmp_path, monkeypatch):
    """A table above the store's compression threshold (SWE profiles on a 0.1 mm grid) is compared as the store
    holds it (name.csv.gz), on both sides: an unchanged solver is declared identical."""
    path = write_campaign(tmp_path, 'scenes = ["TINY"]\nsolvers = ["swe"]\n[tiers.a]\nswe = { dx = 0.0001 }\n',
                          name="evidence")
    campaign = load_campaign(path)
    results, out = tmp_path / "results", tmp_path / "runs"
    validate(campaign, out, results, progress=False)
    stored, _ = read_run(campaign.runs[0].folder(results))
    assert "profiles.csv.gz" in stored.files
    monkeypatch.setattr(equivalence, "code_version", lambda solver: "refactored")
    same, lines = equivalence.declare("swe", results, out, str(path), progress=False, baseline_code=_old_code(tmp_path))
    assert same and lines[1:] == ["a/tiny/swe: identical"]


def test_the_old_code_is_exported_from_the_commit_named_and_an_unknown_one_is_refused(tmp_path):
    """`dambreak equivalent --baseline COMMIT` runs the old code of that commit: its export holds the commit's
    files (a stale file of an earlier export is gone); a name git does not know is refused with that name."""
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD~1"], capture_output=True,
                          text=True).stdout.strip()
    folder = tmp_path / "code"
    (folder / "stale").mkdir(parents=True)
    equivalence.export_revision(head, folder)
    shown = subprocess.run(["git", "-C", str(ROOT), "show", f"{head}:swe/dambreak.py"], capture_output=True)
    assert (folder / "swe" / "dambreak.py").read_bytes() == shown.stdout and not (folder / "stale").exists()
    with pytest.raises(equivalence.EquivalenceError, match="'no-such-commit'"):
        equivalence.export_revision("no-such-commit", folder)
