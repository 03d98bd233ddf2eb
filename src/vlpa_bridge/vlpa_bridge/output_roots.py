"""Where the graph may write: mission folders are confined to configured roots.

Any DDS peer can send a goal or publish a route naming an `output_dir`; the nodes write there with
the rights of whoever started them. A folder is accepted only when its real path (`..` and
symlinks resolved) lies inside one of the roots; a relative one resolves under the first root.
"""
from __future__ import annotations

import os
import tempfile
from typing import Sequence

from .errors import BridgeCode, BridgeError


def default_roots() -> list[str]:
    """`vlpa_out` under the directory the graph started in, and the system temp directory."""
    return [os.path.abspath('vlpa_out'), tempfile.gettempdir()]


def resolve_output_dir(requested: str, roots: Sequence[str], mission_id: str) -> str:
    """The absolute folder for a mission's files: `requested`, or <first root>/<mission_id>
    when it is empty. INVALID_INPUT when it falls outside every root."""
    if not roots:
        raise BridgeError(BridgeCode.INVALID_INPUT, 'no output_roots are configured')
    real_roots = [os.path.realpath(os.path.expanduser(root)) for root in roots]
    if not requested:
        if mission_id in ('', '.', '..') or os.path.basename(mission_id) != mission_id:
            raise BridgeError(BridgeCode.INVALID_INPUT,
                              f'mission_id {mission_id!r} cannot name a folder; give the '
                              'mission an output_dir')
        requested = mission_id
    if '\0' in requested:
        raise BridgeError(BridgeCode.INVALID_INPUT, 'output_dir contains a NUL character')
    folder = os.path.realpath(os.path.join(real_roots[0], os.path.expanduser(requested)))
    if not any(folder == root or folder.startswith(root.rstrip(os.sep) + os.sep)
               for root in real_roots):
        raise BridgeError(BridgeCode.INVALID_INPUT,
                          f'output_dir {requested!r} resolves to {folder}, outside the allowed '
                          f'output roots ({", ".join(real_roots)}); start the graph with '
                          '--output-root to allow another folder')
    return folder
