"""nsga2's archive (:class:`tune.search.state.Archive`): appended a generation at a time into
growing buffers, it reads as the stack of everything appended, in order."""

from __future__ import annotations

import numpy as np
import pytest

from tune.search.state import Archive


def _empty(k: int = 3, n: int = 5) -> Archive:
    return Archive(
        {"x": np.empty((0, k)), "gains": np.empty((0, n)), "objectives": np.empty((0, 2)),
         "cost": np.empty(0)}
    )  # fmt: skip


def test_the_archive_reads_as_the_stack_of_its_generations():
    rng = np.random.default_rng(0)
    archive = _empty()
    told = []
    for size in [1, 7, 12, 12, 3, 40, 1, 100]:
        rows = {"x": rng.uniform(-1, 1, (size, 3)), "gains": rng.uniform(0, 9, (size, 5)),
                "objectives": rng.uniform(0, 1, (size, 2)), "cost": rng.uniform(0, 1, size)}  # fmt: skip
        archive.append(**rows)
        told.append(rows)
        for key in Archive.COLUMNS:
            np.testing.assert_array_equal(archive[key], np.concatenate([t[key] for t in told]))
    assert list(archive) == list(Archive.COLUMNS) and len(archive["cost"]) == 176


def test_a_column_read_earlier_keeps_its_rows_after_more_are_appended():
    archive = _empty(k=1, n=1)
    archive.append(x=[[0.5]], gains=[[2.0]], objectives=[[1.0, 2.0]], cost=[3.0])
    early = archive["cost"]
    for i in range(100):  # forces the buffers to grow several times
        archive.append(x=[[0.0]], gains=[[1.0]], objectives=[[0.0, 0.0]], cost=[float(i)])
    assert early.tolist() == [3.0] and archive["cost"][0] == 3.0 and len(archive["cost"]) == 101


def test_an_archive_needs_every_column():
    with pytest.raises(ValueError, match="x, gains, objectives, cost"):
        Archive({"x": np.empty((0, 1))})
