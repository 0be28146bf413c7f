"""Chemical comparators, their equivalence and the exact sensed regions (docs/method.md §7)."""

from __future__ import annotations

import numpy as np
import pytest

from cyberfree.scenario import paper_scenario
from cyberfree.sensors import (
    Comparator,
    RegionMap,
    SensorError,
    bisector,
    comparator_library,
    count_regions,
    distinct_comparators,
    equivalence_classes,
    parse_sensors,
    region_codes,
    region_map,
    sample_in_regions,
    sensor_pairs,
)

# Exact region counts measured on the paper scenario, D = [0, 4] x [0, 6]:
#   low (1/2, 1/5) -> 4, medium (1/2 .. 1/6) -> 11, high (10 distinct) -> 28.
# The paper reports 9 (medium) and 32 (high); its D is not stated and its figure is not
# an exact count. For this D the numbers below are confirmed by the raster test.
EXPECTED_COUNTS = {"low": 4, "medium": 11, "high": 28}

PAPER_CLASSES = [
    ["1/2", "3/4", "5/6"],
    ["1/3", "2/4"],
    ["1/4"],
    ["1/5", "2/6"],
    ["1/6"],
    ["2/3"],
    ["2/5"],
    ["3/5", "4/6"],
    ["3/6"],
    ["4/5"],
]


@pytest.fixture(scope="module")
def scn():
    return paper_scenario()


@pytest.fixture(scope="module")
def raster(scn):
    """Cell centres of a 2000 x 3000 raster of D, shifted by an irrational fraction of a cell
    so that no point lies exactly on a bisector (ties would read 0 on both sides)."""
    (x0, x1), (y0, y1) = scn.bounds
    nx, ny = 2000, 3000
    x = x0 + (np.arange(nx) + 0.5 + (np.sqrt(2) - 1.4)) * (x1 - x0) / nx
    y = y0 + (np.arange(ny) + 0.5 + (np.pi - 3.1)) * (y1 - y0) / ny
    assert x.max() < x1 and y.max() < y1
    return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


# ----------------------------------------------------------------------------------------
# Comparator and library
# ----------------------------------------------------------------------------------------
def test_comparator_fields():
    c = Comparator(2, 5)
    assert c.name == "2/5" and str(c) == "2/5"
    assert c.pair0 == (1, 4)
    with pytest.raises(SensorError, match="i < j"):
        Comparator(3, 2)
    with pytest.raises(SensorError, match=">= 1"):
        Comparator(0, 2)
    assert sorted([Comparator(2, 3), Comparator(1, 4)])[0] == Comparator(1, 4)


def test_library_is_all_pairs_in_order(scn):
    lib = comparator_library(scn)
    assert len(lib) == 15
    assert [c.name for c in lib][:6] == ["1/2", "1/3", "1/4", "1/5", "1/6", "2/3"]
    assert list(lib) == sorted(lib)
    assert all(c.i < c.j for c in lib)


def test_sensor_pairs(scn):
    pairs = sensor_pairs(parse_sensors("1/2,3/6", scn))
    assert pairs.dtype == np.int64
    np.testing.assert_array_equal(pairs, [[0, 1], [2, 5]])
    assert sensor_pairs(()).shape == (0, 2)


# ----------------------------------------------------------------------------------------
# Bisector geometry and readings
# ----------------------------------------------------------------------------------------
def test_bisector_sides_read_one_and_zero(scn):
    lib = comparator_library(scn)
    xy = scn.source_xy
    pairs = sensor_pairs(lib)
    a, b = xy[pairs[:, 0]], xy[pairs[:, 1]]
    mid = 0.5 * (a + b)
    d = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
    along = np.stack([-d[:, 1], d[:, 0]], axis=1)  # along the bisector
    for off in (0.0, 0.7, -1.3):
        near_i = mid + off * along - 1e-6 * d  # just on source i's side
        near_j = mid + off * along + 1e-6 * d
        for k, comp in enumerate(lib):
            assert region_codes(near_i[k], scn, [comp]) == 1, comp.name
            assert region_codes(near_j[k], scn, [comp]) == 0, comp.name
    for comp in lib:  # the reading is the half-plane n.p < c of the bisector
        n, c = bisector(comp, scn)
        assert np.isfinite(n).all() and np.isfinite(c)
        assert np.isclose(np.linalg.norm(n), 1.0)


def test_reading_on_a_source_is_finite_and_correct(scn):
    lib = comparator_library(scn)
    codes = region_codes(scn.source_xy, scn, lib)  # each source position, all 15 sensors
    assert codes.dtype == np.int64 and codes.shape == (6,)
    for src in range(6):
        for k, comp in enumerate(lib):
            bit = (codes[src] >> k) & 1
            if comp.i - 1 == src:
                assert bit == 1, (src, comp.name)
            elif comp.j - 1 == src:
                assert bit == 0, (src, comp.name)


def test_eps_clamps_both_distances(scn):
    # a scenario file may not have eps this wide (it breaks the bisector geometry), but the
    # reading itself must still clamp both distances
    wide = scn.model_copy(update={"dynamics": scn.dynamics.model_copy(update={"eps": 1.5})})
    c12 = [Comparator(1, 2)]  # sources (1, 5) and (3, 5)
    assert region_codes([2.0, 5.0], wide, c12) == 0  # both r < eps: a tie, not "exceeds"
    assert region_codes([1.8, 5.0], wide, c12) == 0  # x < 2 but r1, r2 < eps: a tie
    assert region_codes([1.2, 5.0], wide, c12) == 1  # r1 clamped to 1.5 < r2 = 1.8
    assert region_codes([0.0, 5.0], wide, c12) == 1  # r1 = 1.5 (clamped) < r2 = 3
    assert region_codes([2.0, 5.0], scn, c12) == 0  # exactly on the bisector: a tie


def test_region_codes_shape_and_bit_order(scn):
    sensors = parse_sensors("1/2,1/5", scn)  # bit 0: x < 2, bit 1: y > 3
    pts = np.array([[[0.5, 5.5], [3.5, 5.5]], [[0.5, 0.5], [3.5, 0.5]]])
    codes = region_codes(pts, scn, sensors)
    assert codes.shape == (2, 2)
    np.testing.assert_array_equal(codes, [[0b11, 0b10], [0b01, 0b00]])
    swapped = region_codes(pts, scn, sensors[::-1])
    np.testing.assert_array_equal(swapped, [[0b11, 0b01], [0b10, 0b00]])
    assert region_codes(np.zeros((0, 2)), scn, sensors).shape == (0,)
    with pytest.raises(ValueError, match="shape"):
        region_codes(np.zeros((4, 3)), scn, sensors)


# ----------------------------------------------------------------------------------------
# Equivalence
# ----------------------------------------------------------------------------------------
def test_paper_library_reduces_15_to_10(scn):
    classes = equivalence_classes(scn)
    assert [[c.name for c in cl] for cl in classes] == PAPER_CLASSES
    assert sum(len(cl) for cl in classes) == 15
    assert [c.name for c in distinct_comparators(scn)] == [cl[0] for cl in PAPER_CLASSES]


def test_equivalent_comparators_agree_on_d(scn, raster):
    pts = raster[::20, ::20]
    for cl in equivalence_classes(scn):
        codes = region_codes(pts, scn, cl)
        full = (1 << len(cl)) - 1
        assert set(np.unique(codes)) <= {0, full}, [c.name for c in cl]


def test_complement_equivalence_and_constant_class(scn):
    # 1/2 reads x < 2, 3/4 reads x > 2: equivalent up to complement.
    mirrored = scn.with_changes(sources={"positions": [[1, 5], [3, 5], [3, 3], [1, 3]]})
    classes = equivalence_classes(mirrored)
    assert ("1/2", "3/4") in [tuple(c.name for c in cl) for cl in classes]
    rm = region_map(mirrored, parse_sensors("1/2,3/4", mirrored))
    np.testing.assert_array_equal(rm.codes, [0b01, 0b10])  # both bits assigned, one cut
    # Sources 3, 4 far outside D: every bisector but 1/2 misses the interior of D.
    far = scn.with_changes(sources={"positions": [[1, 5], [3, 5], [10, 5], [12, 5]]})
    names = [[c.name for c in cl] for cl in equivalence_classes(far)]
    assert names == [["1/2"], ["1/3", "1/4", "2/3", "2/4", "3/4"]]
    assert count_regions(far, comparator_library(far)) == 2
    # A bisector along an edge of D (x = 0) is constant on D too.
    edge = scn.with_changes(sources={"positions": [[-1, 3], [1, 3], [3, 3]]})
    names = [[c.name for c in cl] for cl in equivalence_classes(edge)]
    assert names == [["1/2"], ["1/3"], ["2/3"]]  # 1/3: x = 1, 2/3: x = 2 cut D
    assert count_regions(edge, comparator_library(edge)) == 3
    assert count_regions(edge, [Comparator(1, 2)]) == 1


# ----------------------------------------------------------------------------------------
# Exact regions
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("design", ["low", "medium", "high"])
def test_region_count_matches_raster(scn, raster, design):
    sensors = parse_sensors(design, scn)
    rm = region_map(scn, sensors)
    assert isinstance(rm, RegionMap) and rm.sensors == sensors
    assert rm.n_regions == count_regions(scn, sensors) == EXPECTED_COUNTS[design]
    seen = np.unique(region_codes(raster, scn, sensors))
    assert np.isin(seen, rm.codes).all()
    assert seen.size == rm.n_regions


def test_all_fifteen_give_the_same_regions_as_the_ten(scn):
    full = region_map(scn, comparator_library(scn))
    assert full.n_regions == EXPECTED_COUNTS["high"]


@pytest.mark.parametrize("design", ["low", "medium", "high"])
def test_region_polygons(scn, design):
    rm = region_map(scn, parse_sensors(design, scn))
    (x0, x1), (y0, y1) = scn.bounds
    assert np.isclose(rm.areas.sum(), (x1 - x0) * (y1 - y0), rtol=1e-12)
    assert (rm.areas > 1e-6).all()
    assert np.all(np.diff(rm.codes) > 0) and rm.codes.dtype == np.int64
    assert not rm.codes.flags.writeable and not rm.polygons[0].flags.writeable
    assert len(rm.polygons) == rm.codes.size == rm.centroids.shape[0]
    np.testing.assert_array_equal(region_codes(rm.centroids, scn, rm.sensors), rm.codes)
    for poly, area in zip(rm.polygons, rm.areas, strict=True):
        assert poly.ndim == 2 and poly.shape[1] == 2 and poly.shape[0] >= 3
        x, y = poly[:, 0], poly[:, 1]
        shoelace = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        assert np.isclose(shoelace, area)  # counter-clockwise
        assert (x >= x0 - 1e-9).all() and (x <= x1 + 1e-9).all()
        assert (y >= y0 - 1e-9).all() and (y <= y1 + 1e-9).all()
    np.testing.assert_array_equal(rm.index_of(rm.codes), np.arange(rm.n_regions))
    assert rm.index_of(np.array([-5]))[0] == -1


def test_region_areas_match_raster_fractions(scn, raster):
    sensors = parse_sensors("high", scn)
    rm = region_map(scn, sensors)
    idx = rm.index_of(region_codes(raster, scn, sensors)).ravel()
    frac = np.bincount(idx, minlength=rm.n_regions) / idx.size
    np.testing.assert_allclose(frac * rm.areas.sum(), rm.areas, atol=0.01)


# ----------------------------------------------------------------------------------------
# Stratified samples
# ----------------------------------------------------------------------------------------
def test_sample_in_regions(scn):
    rm = region_map(scn, parse_sensors("high", scn))
    starts, ridx = sample_in_regions(rm, 50, seed=7)
    assert starts.shape == (50 * rm.n_regions, 2) and ridx.dtype == np.int64
    np.testing.assert_array_equal(ridx, np.repeat(np.arange(rm.n_regions), 50))
    np.testing.assert_array_equal(region_codes(starts, scn, rm.sensors), rm.codes[ridx])
    again, ridx2 = sample_in_regions(rm, 50, seed=7)
    np.testing.assert_array_equal(again, starts)
    np.testing.assert_array_equal(ridx2, ridx)
    other, _ = sample_in_regions(rm, 50, seed=8)
    assert not np.array_equal(other, starts)
    empty, eidx = sample_in_regions(rm, 0, seed=7)
    assert empty.shape == (0, 2) and eidx.shape == (0,)


def test_samples_are_uniform_in_region(scn):
    rm = region_map(scn, parse_sensors("medium", scn))
    k = int(np.argmax([p.shape[0] for p in rm.polygons]))  # a cell with several triangles
    starts, ridx = sample_in_regions(rm, 20000, seed=0)
    pts = starts[ridx == k]
    spread = np.sqrt(rm.areas[k])
    assert np.linalg.norm(pts.mean(axis=0) - rm.centroids[k]) < 0.02 * spread


# ----------------------------------------------------------------------------------------
# Parsing
# ----------------------------------------------------------------------------------------
def test_named_designs(scn):
    assert [c.name for c in parse_sensors("low", scn)] == ["1/2", "1/5"]
    assert [c.name for c in parse_sensors("medium", scn)] == ["1/2", "1/3", "1/4", "1/5", "1/6"]
    assert parse_sensors("high", scn) == distinct_comparators(scn)
    assert len(parse_sensors(" HIGH ", scn)) == 10


def test_lists_keep_order_and_normalise(scn):
    assert [c.name for c in parse_sensors(" 3/6 , 1/2 ", scn)] == ["3/6", "1/2"]
    assert [c.name for c in parse_sensors(["4/5", "1/2"], scn)] == ["4/5", "1/2"]
    assert parse_sensors([Comparator(2, 3), "1/4"], scn) == (Comparator(2, 3), Comparator(1, 4))
    assert parse_sensors("2/1", scn) == (Comparator(1, 2),)
    assert parse_sensors("1 / 2", scn) == (Comparator(1, 2),)


@pytest.mark.parametrize(
    ("spec", "pattern"),
    [
        ("", "empty"),
        ("   ", "empty"),
        ([], "empty"),
        ("1/2,,1/3", "empty item"),
        ("1-2", "'1-2' is malformed"),
        ("a/b", "'a/b' is malformed"),
        ("1/2,1/2/3", "'1/2/3' is malformed"),
        ("1/1", "'1/1' compares source 1 with itself"),
        ("1/9", "'1/9' names unknown source 9; source ids are 1..6"),
        ("0/2", "'0/2' names unknown source 0"),
        ("1/2, 3/4, 1/2", "'1/2' is listed twice"),
        ("1/2,2/1", "'1/2' is listed twice"),
        ([3], "neither a name"),
    ],
)
def test_parse_errors(scn, spec, pattern):
    with pytest.raises(SensorError, match=pattern) as info:
        parse_sensors(spec, scn)
    assert "\n" not in str(info.value)


def test_named_design_too_big_for_scenario(scn):
    small = scn.with_changes(sources={"positions": [[1, 5], [3, 5], [1, 3]]})
    with pytest.raises(SensorError, match="design 'low'.*unknown source 5"):
        parse_sensors("low", small)
    assert [c.name for c in parse_sensors("medium", small)] == ["1/2", "1/3"]
