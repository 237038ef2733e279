"""Board symmetries for data augmentation: maps of cells and actions under rotations and mirrors.

A symmetry is a pair (cell_map, action_map): the cell at flattened spatial index x of a [C, H, W]
observation moves to cell_map[x], and action a becomes action_map[a]. The learner applies the
same symmetry to a sample's observation, its K unrolled actions and its policy targets, which is
valid wherever the rules are invariant under it (AlphaGo Zero's 8 dihedral symmetries for Go).
"""

from __future__ import annotations

import numpy as np

Symmetry = tuple[np.ndarray, np.ndarray]


def dihedral_cell_maps(size: int) -> list[np.ndarray]:
    """The 8 rotations and reflections of a size x size grid as maps of flattened cells [8, n*n]."""
    grid = np.arange(size * size).reshape(size, size)
    maps = []
    for k in range(4):
        for flip in (False, True):
            image = np.rot90(grid, k)
            if flip:
                image = image.T
            # image[i, j] holds the cell that lands at (i, j): invert to "where each cell goes".
            cell_map = np.empty(size * size, np.int64)
            cell_map[image.ravel()] = np.arange(size * size)
            maps.append(cell_map)
    return maps


def mirror_columns(rows: int, cols: int) -> Symmetry:
    """Left-right mirror of a rows x cols board whose actions are its columns (connect four)."""
    grid = np.arange(rows * cols).reshape(rows, cols)
    cell_map = np.empty(rows * cols, np.int64)
    cell_map[grid[:, ::-1].ravel()] = np.arange(rows * cols)
    return cell_map, np.arange(cols)[::-1].copy()


def identity(num_cells: int, num_actions: int) -> Symmetry:
    """The symmetry that changes nothing."""
    return np.arange(num_cells), np.arange(num_actions)
