"""Shared fixtures: the smoke campaign, run once per session through a Dask LocalCluster (the --scheduler
code path), for the campaign, report and check tests."""
import shutil

import pytest

HAVE_FOAM = shutil.which("interFoam") is not None
NO_FOAM = ("OpenFOAM's interFoam is not on PATH: install it with `sudo apt-get install openfoam` (Debian 12 "
           "gives v1912) or `make openfoam`")


@pytest.fixture(scope="session")
def smoke(tmp_path_factory):
    """(campaign, runs folder, outcomes) of the shipped smoke campaign, run on a 2-worker LocalCluster."""
    if not HAVE_FOAM:
        pytest.skip("the smoke campaign runs interFoam, which is not on PATH (make openfoam installs it)")
    from distributed import LocalCluster

    from comparisons.campaign import load_campaign
    from comparisons.execution import validate
    out = tmp_path_factory.mktemp("smoke") / "runs"
    campaign = load_campaign("smoke")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      env={"NUMBA_NUM_THREADS": "1"}) as cluster:
        outcomes = validate(campaign, out=out, scheduler=cluster.scheduler_address, progress=False)
    return campaign, out, outcomes
