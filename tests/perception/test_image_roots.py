"""image_path confined to image_roots by real path."""
import os

import pytest

from vlpa_perception.errors import PerceptionCode, PerceptionError
from vlpa_perception.image_roots import EVERYWHERE, confine_image_path


def test_inside_is_its_real_path_and_everywhere_allows_any(tmp_path):
    (tmp_path / 'a.png').write_bytes(b'')
    assert confine_image_path(str(tmp_path / 'x' / '..' / 'a.png'), [str(tmp_path)]) == \
        os.path.realpath(tmp_path / 'a.png')
    assert confine_image_path('/etc/hostname', EVERYWHERE) == os.path.realpath('/etc/hostname')


@pytest.mark.parametrize('path', ['../other/a.png', 'link.png', 'a.png\0'])
def test_a_way_out_is_refused(tmp_path, path):
    root = tmp_path / 'root'
    root.mkdir()
    (tmp_path / 'other').mkdir()
    (root / 'link.png').symlink_to(tmp_path / 'other')
    with pytest.raises(PerceptionError) as refused:
        confine_image_path(str(root / path), [str(root)])
    assert refused.value.code == PerceptionCode.INVALID_INPUT


def test_a_root_is_not_a_prefix_of_its_sibling(tmp_path):
    (tmp_path / 'data-other').mkdir()
    with pytest.raises(PerceptionError):
        confine_image_path(str(tmp_path / 'data-other' / 'a.png'), [str(tmp_path / 'data')])
