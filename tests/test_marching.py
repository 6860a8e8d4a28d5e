"""The compiled FMM (ncm_cli/geodesic/marching.py) gives scikit-fmm's fields bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import skfmm
from scipy import ndimage

from ncm_cli.geodesic import fmm_distance, marching
from ncm_cli.local_planner.field_planner import fmm_travel_time

pytest.importorskip("numba")


def scikit_fmm(free, sources, speed=None, dx=1.0, order=1, narrow=0.0):
    """The field as the callers used to take it from scikit-fmm (None: scikit-fmm refused)."""
    phi = np.ones(free.shape)
    phi[sources] = 0.0
    masked = np.ma.MaskedArray(phi, mask=~free)
    try:
        if speed is None:
            field = skfmm.distance(masked, dx=dx, order=order, narrow=narrow)
        else:
            field = skfmm.travel_time(masked, speed, dx=dx, order=order, narrow=narrow)
    except ValueError:
        return None
    out = np.asarray(np.ma.filled(field, np.inf), dtype=np.float64)
    out[~free] = np.inf
    out[sources] = 0.0
    return out


def random_grid(rng):
    h, w = (int(v) for v in rng.integers(3, 90, size=2))
    occupied = ndimage.binary_dilation(rng.random((h, w)) < rng.uniform(0, 0.4), iterations=int(rng.integers(0, 3)))
    sources = np.zeros((h, w), dtype=bool)
    for _ in range(int(rng.integers(1, 4))):
        sources[rng.integers(0, h), rng.integers(0, w)] = True
    return ~occupied | sources, sources, occupied


@pytest.mark.parametrize("kind", ["distance order 2", "distance order 2, narrow band", "distance order 1", "travel time order 1"])
def test_random_grids_give_scikit_fmms_values_bit_for_bit(kind):
    """Among these grids, four second-order updates have no real root and fall back to first
    order (counted with the jit off), so that branch is compared too."""
    rng = np.random.default_rng(len(kind))
    compared = 0
    for _ in range(150):
        free, sources, occupied = random_grid(rng)
        speed, order, narrow = None, 2, 0.0
        dx = float(rng.choice([1.0, 0.1, 0.2, 0.4]))
        if kind.endswith("narrow band"):
            narrow = float(rng.uniform(1, 30)) * dx
        if kind == "distance order 1":
            order = 1
        if kind.startswith("travel time"):
            order, dx = 1, 1.0
            # Slow next to walls, as the local planner's obstacle resistance makes it.
            speed = 0.1 + np.minimum(rng.uniform(2, 8), ndimage.distance_transform_edt(~occupied)) * rng.uniform(0.05, 1.0)
        want = scikit_fmm(free, sources, speed, dx, order, narrow)
        got = marching.march(free, sources, speed, dx, order, narrow)
        assert want is not None and got is not None
        np.testing.assert_array_equal(got, want)
        compared += int(np.isfinite(want).sum())
    assert compared > 3_000


def test_no_source_gives_no_field():
    free = np.ones((5, 6), dtype=bool)
    assert marching.march(free, np.zeros_like(free)) is None
    assert np.isinf(fmm_distance(free, np.zeros_like(free))).all()
    out = fmm_travel_time(free, np.zeros_like(free), np.ones(free.shape))
    assert np.isinf(out).all()
    with pytest.raises(ValueError, match="order"):
        marching.march(free, np.zeros_like(free), order=3)


def test_the_callers_give_the_same_fields_with_and_without_numba(monkeypatch):
    rng = np.random.default_rng(7)
    fields = []
    for _ in range(20):
        free, sources, occupied = random_grid(rng)
        speed = 0.5 + np.minimum(4.0, ndimage.distance_transform_edt(~occupied))
        fields.append((free & ~sources, sources, speed))
    compiled = [(fmm_distance(t, s, dx=0.2), fmm_distance(t, s, dx=0.2, max_m=2.0), fmm_travel_time(t, s, v)) for t, s, v in fields]
    monkeypatch.setattr(marching, "available", lambda: False)
    for (t, s, v), got in zip(fields, compiled):
        want = (fmm_distance(t, s, dx=0.2), fmm_distance(t, s, dx=0.2, max_m=2.0), fmm_travel_time(t, s, v))
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)


def test_every_field_of_an_episode_is_scikit_fmms(monkeypatch):
    """The loop's own fields (local planner travel times, CoScan's oracle distances with and
    without a narrow band), each one checked against scikit-fmm as the episode runs."""
    from ncm_cli.config import compose, with_values
    from ncm_cli.episode import run_episode

    march = marching.march
    checked = {"fields": 0, "travel": 0, "narrow": 0}

    def march_and_compare(free, sources, speed=None, dx=1.0, order=1, narrow=0.0):
        got = march(free, sources, speed, dx, order, narrow)
        want = scikit_fmm(free, sources, speed, dx, order, narrow)
        assert (got is None) == (want is None)
        if got is not None:
            np.testing.assert_array_equal(got, want)
        checked["fields"] += 1
        checked["travel"] += speed is not None
        checked["narrow"] += narrow > 0
        return got

    monkeypatch.setattr(marching, "march", march_and_compare)
    cfg = compose(["planner=coscan", "sim=grid", "log.mcap=false"])
    cfg = with_values(cfg, episode={"max_steps_base": 120, "max_steps_per_m2": 0})
    run_episode(cfg, "procedural:middle:7", 0)
    assert checked["travel"] > 20 and checked["fields"] - checked["travel"] > 20
