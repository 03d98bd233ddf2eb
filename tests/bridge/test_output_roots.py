"""Mission folders stay inside the configured roots, whatever a request names."""
import os

import pytest

from vlpa_bridge.errors import BridgeCode, BridgeError
from vlpa_bridge.output_roots import resolve_output_dir


@pytest.fixture
def roots(tmp_path):
    first, second = tmp_path / 'first', tmp_path / 'second'
    first.mkdir()
    second.mkdir()
    return [str(first), str(second)]


def test_folders_inside_a_root_are_absolute_and_relative_ones_go_under_the_first(roots):
    assert resolve_output_dir('m1', roots, 'id') == os.path.join(roots[0], 'm1')
    assert resolve_output_dir(os.path.join(roots[1], 'a', 'b'), roots, 'id') == \
        os.path.join(roots[1], 'a', 'b')
    assert resolve_output_dir('', roots, 'abc123') == os.path.join(roots[0], 'abc123')
    assert resolve_output_dir(roots[1], roots, 'id') == roots[1]


@pytest.mark.parametrize('requested', ['/etc/cron.d', '../escape', 'a/../../escape', '~'])
def test_a_folder_outside_every_root_is_refused_with_a_code(roots, requested):
    with pytest.raises(BridgeError) as caught:
        resolve_output_dir(requested, roots, 'id')
    assert caught.value.code == BridgeCode.INVALID_INPUT
    assert 'outside the allowed output roots' in caught.value.message


def test_a_symlink_out_of_a_root_is_refused(roots, tmp_path):
    outside = tmp_path / 'outside'
    outside.mkdir()
    os.symlink(outside, os.path.join(roots[0], 'link'))
    with pytest.raises(BridgeError, match='outside the allowed'):
        resolve_output_dir('link/mission', roots, 'id')


def test_a_root_that_is_itself_a_symlink_still_contains_its_folders(roots, tmp_path):
    alias = tmp_path / 'alias'
    os.symlink(roots[0], alias)
    assert resolve_output_dir(str(alias / 'm'), [str(alias)], 'id') == \
        os.path.join(roots[0], 'm')


@pytest.mark.parametrize('mission_id', ['', '..', 'a/b'])
def test_a_mission_id_that_cannot_name_a_folder_needs_an_output_dir(roots, mission_id):
    with pytest.raises(BridgeError, match='cannot name a folder'):
        resolve_output_dir('', roots, mission_id)


def test_a_prefix_of_a_root_name_is_not_inside_it(roots):
    with pytest.raises(BridgeError, match='outside'):
        resolve_output_dir(roots[0] + '-evil', roots, 'id')
