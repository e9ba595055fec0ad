import pytest

from molt_core.table import MODALITIES, HsvRange, modality_preset


@pytest.mark.parametrize("name,n,radius", [("blackball", 16, 28.5), ("carom", 3, 28.5), ("snooker", 22, 25.5)])
def test_presets_follow_the_paper(name, n, radius):
    m = modality_preset(name)
    assert len(m.balls) == n
    assert all(b.radius_mm == radius for b in m.balls)
    assert m.table.length_mm == 1854 and m.table.width_mm == 935
    assert m.ball("white").colour == "white"
    assert m.table.has_pockets == (name != "carom")
    assert len(m.table.pockets()) == (0 if name == "carom" else 6)


def test_snooker_set():
    counts = modality_preset("snooker").count_by_colour()
    assert counts == {"red": 15, "yellow": 1, "green": 1, "brown": 1, "blue": 1, "pink": 1, "black": 1, "white": 1}


def test_unknown_modality_names_allowed():
    with pytest.raises(ValueError, match="allowed: " + ", ".join(MODALITIES)):
        modality_preset("pool9")


def test_hsv_range_bounds():
    with pytest.raises(ValueError, match="h="):
        HsvRange(h=(10, 200))


def test_camera_scale_matches_paper():
    cam = modality_preset("blackball").camera
    # 3.47 mm per pixel in the paper at 640x480 from 1853 mm
    assert 1 / cam.px_per_mm(640) == pytest.approx(3.53, abs=0.1)


def test_pocket_setback_is_bounded_by_the_pocket_size():
    from molt_core.table import TableSpec
    TableSpec(corner_pocket_radius_mm=50.0, side_pocket_radius_mm=45.0, corner_pocket_setback_mm=35.0,
              side_pocket_setback_mm=-44.0)
    for kw in (dict(corner_pocket_radius_mm=50.0, corner_pocket_setback_mm=35.5),
               dict(side_pocket_radius_mm=45.0, side_pocket_setback_mm=45.0),
               dict(side_pocket_radius_mm=45.0, side_pocket_setback_mm=float("nan")),
               dict(side_pocket_setback_mm=1.0)):  # no side pockets to set back
        name = next(k for k in kw if k.endswith("setback_mm"))
        with pytest.raises(ValueError, match=f"TableSpec.{name}="):
            TableSpec(**kw)
