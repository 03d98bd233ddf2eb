"""Isolate every test session's DDS traffic (its own domain id, localhost discovery only), and
speak MAVLink 2 in every pymavlink import, whichever test imports it first. Also: where the
nano30 benchmark lives (absent -> the tests that need it skip)."""
import os
import random
from pathlib import Path

import pytest

os.environ['ROS_DOMAIN_ID'] = str(random.Random(os.getpid()).randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ['MAVLINK20'] = '1'

REPO = Path(__file__).resolve().parents[1]
NANO30 = Path(os.environ.get('VLPA_NANO30_DIR', REPO.parent / 'shared' / 'benchmark' / 'nano30'))


@pytest.fixture(scope='session')
def nano30_dir() -> Path:
    if not (NANO30 / 'paper_outputs').is_dir() or not (NANO30 / 'human').is_dir():
        pytest.skip(f'nano30 benchmark data not found at {NANO30} '
                    '(set VLPA_NANO30_DIR to run the reproduction checks)')
    return NANO30
