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
