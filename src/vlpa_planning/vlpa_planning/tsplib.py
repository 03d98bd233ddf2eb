"""TSPLIB EUC_2D instances (Reinelt, 1991): reading a .tsp file and its distance matrix.

TSPLIB's EUC_2D distance is nint(sqrt(dx^2 + dy^2)), rounded half up to an integer; optimal
tour lengths are stated in that metric.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Instance:
    name: str
    coords: np.ndarray  # (N, 2), in file order: node 1 of the file is row 0

    def distances(self) -> np.ndarray:
        return euc_2d(self.coords)


def euc_2d(coords) -> np.ndarray:
    """TSPLIB EUC_2D matrix: int(sqrt(dx^2 + dy^2) + 0.5), as float64."""
    c = np.asarray(coords, dtype=np.float64)
    return np.floor(np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1)) + 0.5)


def read(path) -> Instance:
    """A TSPLIB file with EDGE_WEIGHT_TYPE EUC_2D and a NODE_COORD_SECTION."""
    path = Path(path)
    name, kind, dimension, coords = path.stem, None, None, []
    lines = iter(path.read_text().splitlines())
    for line in lines:
        key, _, value = (s.strip() for s in line.partition(':'))
        if key == 'NAME':
            name = value
        elif key == 'EDGE_WEIGHT_TYPE':
            kind = value
        elif key == 'DIMENSION':
            dimension = int(value)
        elif key == 'NODE_COORD_SECTION':
            for row in lines:
                if row.strip() in ('EOF', ''):
                    break
                coords.append([float(x) for x in row.split()[1:3]])
            break
    if kind != 'EUC_2D':
        raise ValueError(f'{path}: EDGE_WEIGHT_TYPE {kind}, only EUC_2D is read')
    if dimension != len(coords):
        raise ValueError(f'{path}: DIMENSION {dimension} but {len(coords)} coordinates')
    return Instance(name, np.array(coords))


def read_optima(path) -> dict[str, float]:
    """optima.txt: one `NAME LENGTH` a line."""
    optima = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            name, length = line.split()
            optima[name] = float(length)
    return optima
