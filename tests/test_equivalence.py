"""Declaring new solver code equivalent (comparisons.equivalence): the evidence reruns and is compared checksum by
checksum; identical results keep the old entries current in every campaign, one changed number declares nothing."""
import json
import shutil

from comparisons import equivalence, store
from comparisons.campaign import load_campaign
from comparisons.contract import read_run, write_run
from comparisons.execution import CostModel, status, validate
from comparisons.store import accepted_versions
from test_campaign import write_campaign

EVIDENCE = 'scenes = ["TINY"]\nsolvers = ["swe", "sph"]\n[tiers.a]\n'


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


def test_identical_evidence_keeps_old_entries_current_and_a_changed_number_declares_nothing(tmp_path, monkeypatch):
    path = write_campaign(tmp_path, EVIDENCE, name="evidence")
    campaign = load_campaign(path)
    results, out = tmp_path / "results", tmp_path / "runs"
    validate(campaign, out, results, progress=False)
    sph = next(r for r in campaign.runs if r.solver == "sph")
    old, _ = read_run(sph.folder(results))
    same, lines = equivalence.declare("sph", results, out, str(path), progress=False)
    assert same and lines == [f"a/tiny/sph: made by {old.code_version}, already current"]
    assert not (results / store.EQUIVALENCES).exists()

    # another code version (as after a refactor): the rerun gives the same tables, so the old entry stays current
    monkeypatch.setattr(equivalence, "code_version", lambda solver: "refactored")
    same, lines = equivalence.declare("sph", results, out, str(path), progress=False)
    assert same and lines == ["a/tiny/sph: identical"]
    assert (out / "evidence-rerun" / "store" / "evidence" / "a" / "tiny" / "sph" / "run.json").exists()
    assert accepted_versions(results, "sph", "refactored") == {"refactored", old.code_version}
    [declared] = json.loads((results / store.EQUIVALENCES).read_text())
    assert (declared["version"], declared["same_as"], declared["runs"]) == ("refactored", old.code_version,
                                                                          ["a/tiny/sph"])

    # a stored front one micrometre off: the new code does not reproduce it, nothing is declared
    record, tables = read_run(sph.folder(results))
    fronts = tables["fronts"].to_dict("list")
    fronts["x_front"][-1] += 1e-6
    write_run(tmp_path / "edited", record, {**{k: v.to_dict("list") for k, v in tables.items()}, "fronts": fronts})
    shutil.rmtree(sph.folder(results))
    store.put(tmp_path / "edited", sph.folder(results))
    monkeypatch.setattr(equivalence, "code_version", lambda solver: "changed")
    same, lines = equivalence.declare("sph", results, out, str(path), progress=False)
    assert not same and lines == ["a/tiny/sph: differs in fronts.csv, particles.npz"]
    assert len(json.loads((results / store.EQUIVALENCES).read_text())) == 1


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
    same, lines = equivalence.declare("swe", results, out, str(path), progress=False)
    assert same and lines == ["a/tiny/swe: identical"]
