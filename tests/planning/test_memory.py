"""Memory over many missions: a planning node must not keep anything per mission.

The tsp and astar nodes used to grow ~41 MB per 100 missions each (`vlpa bench soak`): every
mission's grid and its search workspaces stayed in planner's cache. Here counted in-process
(tracemalloc, no timing): the node classes plan the soak's scenes, and what Python holds after
`WARM` missions is compared with what it holds `COUNT` missions later.
"""
import gc
import tracemalloc
import weakref

import pytest

pytest.importorskip('vlpa_interfaces.msg', reason='the workspace is not built and sourced '
                    '(./setup.sh; source install/setup.bash)')

import rclpy  # noqa: E402

from vlpa_bringup.bench.soak import tile_scene  # noqa: E402
from vlpa_planning import planner  # noqa: E402
from vlpa_planning.astar_node import AstarNode  # noqa: E402
from vlpa_planning.grid import ObstacleGrid  # noqa: E402
from vlpa_planning.tsp_node import TspNode  # noqa: E402

WARM, COUNT = 10, 30
# The goal is under 10 MB per 100 missions per node; before the fix both nodes together held
# 92 MB more per 100 missions, after it 0.0 MB.
BOUND_MB_PER_100 = 3.0


def _grid(offset: float) -> ObstacleGrid:
    return ObstacleGrid.from_obstacles(512, 512, 5.0, discs=[(250.0 + offset, 250.0, 60.0)])


def test_a_thread_keeps_the_search_of_its_last_grid_only():
    first, second = _grid(0.0), _grid(10.0)
    targets = [(450.0, 450.0), (450.0, 60.0), (60.0, 450.0)]
    planner.plan_route((60.0, 60.0), targets, first, closed=True)
    search = planner.search_for(first)
    assert planner.search_for(first) is search  # reused while the grid is the same
    planner.plan_route((60.0, 60.0), targets, second, closed=True)
    gone = weakref.ref(first)
    del first, search
    gc.collect()
    assert gone() is None, 'a later grid must free the earlier grid and its search'


@pytest.fixture
def planning_nodes():
    rclpy.init()
    nodes = TspNode(), AstarNode()
    yield nodes
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown()


def test_nodes_hold_no_memory_per_mission(planning_nodes):
    tsp, astar = planning_nodes
    scenes = [tile_scene(30 + k) for k in range(5)]

    def missions(first: int, last: int) -> None:
        for i in range(first, last):
            scene = scenes[i % len(scenes)]
            scene.mission_id = f'memory-{i}'
            astar._on_ordered(tsp.order(scene))

    tracemalloc.start()  # before the first mission: what the warm-up missions made is traced
    try:
        missions(0, WARM)
        gc.collect()
        before = tracemalloc.take_snapshot()
        missions(WARM, WARM + COUNT)
        gc.collect()
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    stats = after.compare_to(before, 'lineno')
    growth_mb = sum(s.size_diff for s in stats) / 2 ** 20
    top = '\n'.join(str(s) for s in stats[:5])
    assert growth_mb * 100 / COUNT < BOUND_MB_PER_100, \
        f'{growth_mb:.1f} MB more after {COUNT} missions; largest growth:\n{top}'
