"""An area through the whole graph: a GeoTIFF without a georef field, pointed at in windows,
with the action's feedback telling each window, as `vlpa plan` prints it."""
import re

import yaml

from graph_helpers import PAPER_INSTRUCTION, plan, running_graph
from raster_helpers import UTM16N, write_geotiff
from vlpa_bringup.graph import default_params_file
from vlpa_interfaces.action import PlanMission
from vlpa_interfaces.msg import ErrorCode
from vlpa_perception.synthetic import make_tile


def test_an_area_in_windows_reports_each_window_and_plans(tmp_path):
    params = yaml.safe_load(open(default_params_file()))
    params['/**/pointing']['ros__parameters'].update(window_px=320, window_overlap_px=96)
    (tmp_path / 'params.yaml').write_text(yaml.safe_dump(params))
    image, truth = make_tile(seed=12, size=960)
    write_geotiff(tmp_path / 'area.tif', image, UTM16N)
    goal = PlanMission.Goal(instruction=PAPER_INSTRUCTION, image_path=str(tmp_path / 'area.tif'),
                            output_dir=str(tmp_path / 'out'))
    with running_graph(tmp_path, '--params', str(tmp_path / 'params.yaml')) as (_, node, _, _):
        result, feedback = plan(node, goal)
    assert result.error.code == ErrorCode.SUCCESS, f'{result.failed_stage}: {result.error}'
    windows = [re.fullmatch(r'perception: window (\d+) of (\d+) pointed at', f.message)
               for f in feedback if f.stage == 'perception']
    counts = [(int(m[1]), int(m[2])) for m in windows if m]
    assert counts == [(k, 16) for k in range(1, 17)], [f.message for f in feedback]
    progress = [f.progress for f in feedback]
    assert progress == sorted(progress) and 0.0 < progress[0] < 0.3
    assert len(result.route.targets) >= len(truth.buildings) // 2
    xy = [(t.x, t.y) for t in result.route.targets]
    assert len({(round(x / 8), round(y / 8)) for x, y in xy}) == len(xy), 'a target twice'
