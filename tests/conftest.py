from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from ski_fmu import load_ski

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def straight_ski():
    """Constant-width (70 mm) test ski: 18 body segments of 0.1 m and a 0.1 m shovel."""
    return load_ski(DATA / "straight_ski.json")


@pytest.fixture(scope="session")
def wc():
    return load_ski("WC")


@pytest.fixture(scope="session")
def xt():
    return load_ski("XT")


def _run(args):
    from ski_fmu.engine import simulate
    run, law = args
    return simulate(run, law=law, progress=False)


@pytest.fixture(scope="session")
def paper_runs():
    """The paper's four runs (WC, XT x hypoplastic, elastic) at the converged step, Table 1's v0
    and the paper's fitted snow, simulated once per session two at a time."""
    jobs = [(r, law) for r in ("WC", "XT") for law in ("hypoplastic", "elastic")]
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(zip(jobs, pool.map(_run, jobs)))


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """The three FMUs and the SSP, built once per session into a temporary folder."""
    from fmu_src.build import build_all
    out = tmp_path_factory.mktemp("build")
    return build_all(out, progress=lambda m: None)
