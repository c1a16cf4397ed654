"""Harbor geometry: water mask, berths on the quay edge facing the water, props on land or afloat."""

from __future__ import annotations

import numpy as np
import pytest

from harborwatch.sim.harbor import FLOATING_KINDS, Berth, Harbor, Prop, berth_centre, make_harbor

EXT = (0.0, 0.0, 600.0, 400.0)


@pytest.fixture(scope="module", params=[("port", 0), ("port", 1), ("port", 5), ("marina", 2), ("marina", 3)])
def harbor(request):
    style, seed = request.param
    return make_harbor(np.random.default_rng(seed), EXT, style)


def test_water_mask_land_vs_water(harbor):
    land = harbor.land[0]
    inside = land.mean(axis=0)                     # centre of the big shore polygon: deep inland
    assert not harbor.water_mask_contains(inside[None])[0]
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(EXT[0], EXT[2], 400), rng.uniform(EXT[1], EXT[3], 400)])
    wet = harbor.water_mask_contains(pts)
    assert wet.dtype == bool and wet.shape == (400,)
    assert 0.3 < wet.mean() < 0.95                 # land on one side, most of the view is water
    # consistent with an independent point-in-polygon test against the land polygons
    import matplotlib.path as mpath
    on_land = np.zeros(len(pts), bool)
    for poly in harbor.land:
        on_land |= mpath.Path(poly).contains_points(pts)
    assert not (wet & on_land).any()


def test_water_mask_bad_input_and_empty_harbor():
    h = Harbor()
    assert h.water_mask_contains(np.array([[1.0, 2.0], [np.nan, 0.0]])).tolist() == [True, False]
    assert h.water_mask_contains(np.zeros((0, 2))).shape == (0,)
    assert make_harbor(np.random.default_rng(0), EXT, "open").water_mask_contains([[300.0, 200.0]])[0]


def test_berths_lie_on_the_quay_edge_facing_water(harbor):
    berths = harbor.berths()
    assert len(berths) > 0
    for b in berths:
        assert isinstance(b, Berth) and b.max_length > 0
        x, y, h, _ = b
        n = np.array([-np.sin(h), np.cos(h)])
        p = np.array([x, y])
        water_side, land_side = harbor.water_mask_contains(np.array([p + 0.3 * n, p - 0.3 * n]))
        assert water_side and not land_side, b
    for b in berths[:50]:
        cx, cy, ch = berth_centre(b, 4.0)
        assert harbor.water_mask_contains([[cx, cy]])[0]
        assert abs(np.hypot(cx - b.x, cy - b.y) - 2.5) < 1e-9 and ch == b.heading


def test_props_on_land_or_afloat(harbor):
    centres = np.array([[p.x, p.y] for p in harbor.props])
    wet = harbor.water_mask_contains(centres)
    for p, w in zip(harbor.props, wet):
        if p.kind in ("container_stack", "warehouse", "tank", "road", "rail", "bollard", "parking"):
            assert not w, p
        if p.kind == "buoy":
            assert not w          # a buoy blocks its own footprint
    kinds = {p.kind for p in harbor.props}
    if harbor.style == "port":
        assert "bollard" in kinds and "fender" in kinds
    else:
        assert {"pontoon", "finger"} <= kinds
        fl = [p for p in harbor.props if p.kind in FLOATING_KINDS and p.kind != "buoy"]
        assert not harbor.water_mask_contains(np.array([[p.x, p.y] for p in fl])).any()


def test_deterministic_and_varied():
    a = make_harbor(np.random.default_rng(7), EXT, "port")
    b = make_harbor(np.random.default_rng(7), EXT, "port")
    c = make_harbor(np.random.default_rng(8), EXT, "port")
    assert a.props == b.props and all((p == q).all() for p, q in zip(a.land, b.land))
    assert a.props != c.props


def test_bad_style_and_extent():
    with pytest.raises(ValueError, match="style"):
        make_harbor(np.random.default_rng(0), EXT, "lake")
    with pytest.raises(ValueError, match="extent"):
        make_harbor(np.random.default_rng(0), (0, 0, -1, 5), "port")
    with pytest.raises(ValueError, match="extent"):
        make_harbor(np.random.default_rng(0), (0, 0, np.inf, 5), "port")


def test_prop_corners():
    p = Prop("warehouse", 10.0, 5.0, np.pi / 2, 4.0, 2.0, 0)
    c = p.corners()
    assert np.allclose(c.mean(axis=0), [10.0, 5.0])
    assert np.allclose(np.ptp(c, axis=0), [2.0, 4.0])


def test_polygon_on_water_catches_hulls_across_piers():
    pier = np.array([[-1.0, -50.0], [1.0, -50.0], [1.0, 50.0], [-1.0, 50.0]])
    h = Harbor(land=[pier])
    hull = np.array([[-20.0, -3.0], [20.0, -3.0], [20.0, 3.0], [-20.0, 3.0]])
    assert h.water_mask_contains(hull).all()          # every vertex is in the water...
    assert not h.polygon_on_water(hull)               # ...but the hull lies across the pier
    assert h.polygon_on_water(hull + [30.0, 0.0])
    assert not h.polygon_on_water(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert not h.polygon_on_water(np.full((4, 2), np.nan))
    assert Harbor().polygon_on_water(hull)
    real = make_harbor(np.random.default_rng(1), EXT, "port")
    b = real.berths()[0]
    x, y, hd = berth_centre(b, 10.0)
    e, n = np.array([np.cos(hd), np.sin(hd)]), np.array([-np.sin(hd), np.cos(hd)])
    c, L = np.array([x, y]), min(b.max_length, 60.0)
    moored = np.array([c - e * L / 2 - n * 5, c + e * L / 2 - n * 5, c + e * L / 2 + n * 5, c - e * L / 2 + n * 5])
    assert real.polygon_on_water(moored)               # a vessel at a berth fits, clear of the quay


@pytest.mark.parametrize("style", ["port", "marina"])
def test_land_props_never_reach_over_the_water(style):
    """Warehouses, tanks, stacks, car parks lie wholly on land (all four corners), whatever the layout."""
    for seed in range(16):
        ext = EXT if seed % 2 else (0.0, 0.0, 300.0, 200.0)      # small extents: shallow land strips
        h = make_harbor(np.random.default_rng(seed), ext, style)
        for p in h.props:
            if p.kind in ("warehouse", "container_stack", "parking", "tank"):
                assert not h.water_mask_contains(p.corners()).any(), (seed, p)
