"""A run analysed in chunks (issue 24, docs/physics.md §12.1): the summary of any chunking
equals that of the whole run at once, a drive sized from its task is sized from the whole run,
the spilled columns are the columns, and the shown samples are every k-th sample with the
feasibility of each k."""

from __future__ import annotations

import tracemalloc
import weakref
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import pytest

from hydromanip.model.actuators import load_actuators
from hydromanip.model.arm import build_arm
from hydromanip.model.robot import DEFAULT_ACTUATORS, load_robot
from hydromanip.physics.drives import with_drive
from hydromanip.physics.trajectory import Circle, track
from hydromanip.studies import correlation
from hydromanip.studies.pipeline import analyse_trajectory, concatenate
from hydromanip.studies.stream import (
    RANKED,
    SHOWN_SAMPLES,
    analyse_chunks,
    chunk_size,
    run_of,
    trajectory_chunks,
)
from hydromanip.studies.summary import summarise
from tests.summaries import assert_summaries_close


@pytest.fixture(scope="module")
def arm():
    return build_arm(load_robot(), load_actuators(DEFAULT_ACTUATORS))


def _whole_and_chunked(arm, circle, chunk):
    traj = track(arm, circle)
    whole = run_of(analyse_trajectory(arm, circle, traj))
    chunked = analyse_chunks(
        arm, circle, len(traj.t), lambda size: trajectory_chunks(traj, size), chunk=chunk
    )
    return whole, chunked


@pytest.mark.parametrize("chunk", [999, 1000, 1777, 4000])
def test_any_chunking_gives_the_summary_of_the_whole_run(arm, chunk):
    circle = Circle(laps=1, rate=1000.0)  # 4000 samples
    whole, chunked = _whole_and_chunked(arm, circle, chunk)
    assert_summaries_close(summarise(whole, {}), summarise(chunked, {}))


@pytest.mark.parametrize("kind", ["fixed_pump", "electric"])
def test_a_drive_sized_from_its_task_is_sized_from_the_whole_run(arm, kind):
    """The fixed pump's flow is the whole run's peak demand and the electric drive's motors
    come from its RMS torques: the chunked summary (its 'sized' lines included) is the whole
    run's, though the chunks alone would size differently."""
    driven = with_drive(arm, kind)
    circle = Circle(laps=1, rate=1000.0)
    whole, chunked = _whole_and_chunked(driven, circle, 1000)
    a, b = summarise(whole, {}), summarise(chunked, {})
    assert a["sized"] and len(a["sized"]) == len(b["sized"])
    for line_a, line_b in zip(a["sized"], b["sized"], strict=True):
        assert line_a == line_b  # printed to 4-6 digits: the roundings agree
    assert_summaries_close(a, b)


def test_spilled_ranked_columns_are_the_columns_of_the_run(arm, tmp_path):
    circle = Circle(laps=1, rate=1000.0)
    traj = track(arm, circle)
    result = analyse_trajectory(arm, circle, traj)
    run = analyse_chunks(
        arm,
        circle,
        len(traj.t),
        lambda size: trajectory_chunks(traj, size),
        spill=tmp_path,
        chunk=1500,
    )
    cols = result.columns()
    assert sorted(run.ranked) == sorted(RANKED)
    for name in RANKED:
        np.testing.assert_array_equal(run.ranked[name], cols[name])  # per sample: exact


def test_shown_samples_are_every_kth_sample_with_the_worst_feasibility(arm):
    circle = Circle(laps=11, rate=500.0)  # 22000 samples: k = 2
    traj = track(arm, circle)
    result = analyse_trajectory(arm, circle, traj)
    n = len(traj.t)
    k = -(-n // SHOWN_SAMPLES)
    assert k == 2
    run = analyse_chunks(arm, circle, n, lambda size: trajectory_chunks(traj, size), chunk=3001)
    shown = run.shown.columns()
    full = result.columns()
    for name in ("t", "q1", "pA2", "mpe_isotropy", "P_supply"):
        np.testing.assert_array_equal(shown[name], full[name][::k])
    worst = np.minimum.reduceat(full["feasible"], np.arange(0, n, k))
    np.testing.assert_array_equal(shown["feasible"], worst)


def test_chunk_size_is_a_multiple_of_the_shown_stride():
    for samples in (1, 19_999, 20_001, 10**6, 10**7 + 3):
        k = -(-samples // SHOWN_SAMPLES)
        size = chunk_size(samples)
        assert size % k == 0 and size >= k


def test_concatenated_parts_of_a_result_are_the_result(arm):
    circle = Circle(laps=1, rate=250.0)
    result = analyse_trajectory(arm, circle, track(arm, circle))
    n = len(result.traj.t)
    parts = [result.take(slice(a, min(n, a + 300))) for a in range(0, n, 300)]
    joined = concatenate(parts)
    a, b = result.columns(), joined.columns()
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
    np.testing.assert_array_equal(joined.kin.base, result.kin.base)
    np.testing.assert_array_equal(joined.K_L, result.K_L)


class _Counting(Mapping):
    """A run's ranked columns, each a fresh copy when looked up (as a spilled column is read
    from its file); ``most`` counts the copies alive at once."""

    def __init__(self, columns):
        self._columns, self._refs, self.most = columns, [], 0

    def __getitem__(self, name):
        x = np.array(self._columns[name])
        self._refs = [r for r in self._refs if r() is not None] + [weakref.ref(x)]
        self.most = max(self.most, len(self._refs))
        return x

    def __iter__(self):
        return iter(self._columns)

    def __len__(self):
        return len(self._columns)


def test_the_summary_reads_a_long_runs_ranked_columns_one_group_at_a_time(arm, monkeypatch):
    """With groups of one column (a run too long for two in GROUP_BYTES), the summary holds
    the power and one measure column at a time, never all 18 of them, and gives the summary
    of the run's columns held in memory."""
    circle = Circle(laps=1, rate=1000.0)
    run = run_of(analyse_trajectory(arm, circle, track(arm, circle)))
    expected = summarise(run, {})
    monkeypatch.setattr(correlation, "GROUP_BYTES", 8 * run.samples)
    counting = _Counting(run.ranked)
    assert summarise(replace(run, ranked=counting), {}) == expected
    assert counting.most <= 3  # the power, a column, and the copy being read into its row


def _traced_peak(arm, laps: int, spill) -> tuple[int, int]:
    """(samples, tracemalloc's peak [bytes]) of analyse_chunks over a tracked circle of
    ``laps`` laps, the trajectory made before the tracing starts."""
    circle = Circle(laps=laps)
    traj = track(arm, circle)
    tracemalloc.start()
    try:
        analyse_chunks(
            arm, circle, len(traj.t), lambda size: trajectory_chunks(traj, size), spill=spill,
            chunk=8000,
        )  # fmt: skip
        return len(traj.t), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_spilled_runs_memory_does_not_grow_with_its_samples(arm, tmp_path):
    """Four times the samples (40000 against 160000, both shown as 20000 samples) raise the
    traced peak of a spilled run by less than one float a sample: what grows is the
    bookkeeping of each chunk (~10 kB: ~1.3 bytes a sample at 8000-sample chunks), not the
    samples (numpy's allocations are traced, so no buffer escapes the count). Kept in memory,
    the 19 ranked columns alone would be 152 bytes a sample."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    n_short, short = _traced_peak(arm, 20, tmp_path / "a")
    n_long, long = _traced_peak(arm, 80, tmp_path / "b")
    assert n_long == 4 * n_short
    assert long - short < 8 * (n_long - n_short)
