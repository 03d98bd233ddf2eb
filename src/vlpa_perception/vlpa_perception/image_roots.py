"""Where the graph may read images from: a request's `image_path` is confined to roots.

Any DDS peer can name an `image_path`; the pointing node reads it with the rights of whoever
started the graph, and route.png draws what it read. A path is accepted only when its real path
(`..` and symlinks resolved) lies inside one of the roots. The default root `/` allows every
path (a graph on a developer's machine); a robot's graph names its data folders.
"""
from __future__ import annotations

import os
from typing import Sequence

from vlpa_perception.errors import PerceptionCode, PerceptionError

EVERYWHERE = ['/']


def confine_image_path(path: str, roots: Sequence[str]) -> str:
    """The real path of `path`; INVALID_INPUT when it lies outside every root."""
    if not roots:
        raise PerceptionError(PerceptionCode.INVALID_INPUT, 'no image_roots are configured')
    if '\0' in path:
        raise PerceptionError(PerceptionCode.INVALID_INPUT, 'image_path contains a NUL character')
    real = os.path.realpath(os.path.expanduser(path))
    real_roots = [os.path.realpath(os.path.expanduser(root)) for root in roots]
    if any(real == root or real.startswith(root.rstrip(os.sep) + os.sep) for root in real_roots):
        return real
    raise PerceptionError(PerceptionCode.INVALID_INPUT,
                          f'image_path {path!r} resolves to {real}, outside the allowed image '
                          f'roots ({", ".join(real_roots)}); start the graph with --image-root '
                          'to allow another folder')
