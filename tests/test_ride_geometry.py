"""The optional [geometry] table of the car TOML (wheelbase_m, track_m), read and written."""

from __future__ import annotations

import pytest

from gqcar.errors import InputError
from gqcar.io.car_toml import car_to_toml, default_car_path, read_car
from gqcar.params import Geometry

BASE = default_car_path().read_text()


def _write(tmp_path, extra: str):
    p = tmp_path / "car.toml"
    p.write_text(BASE + extra)
    return p


def test_geometry_read_and_round_trip(tmp_path):
    car = read_car(_write(tmp_path, "\n[geometry]\nwheelbase_m = 2.2\ntrack_m = 1\n"))
    assert car.geometry == Geometry(2.2, 1.0)
    again = tmp_path / "again.toml"
    again.write_text(car_to_toml(car))
    assert read_car(again) == car
    assert read_car(default_car_path()).geometry is None


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ("[geometry]\nwheelbase_m = 2.2\n", r"car\.toml: geometry\.track_m: missing key"),
        (
            "[geometry]\nwheelbase_m = 0\ntrack_m = 1\n",
            r"geometry\.wheelbase_m: must be > 0, got 0",
        ),
        ("[geometry]\nwheelbase_m = 2\ntrack_m = 'x'\n", r"geometry\.track_m: must be a number"),
        (
            "[geometry]\nwheelbase_m = 2\ntrack_m = 1\nheight_m = 1\n",
            r"geometry\.height_m: unknown key \(expected wheelbase_m, track_m\)",
        ),
        ("geometry = 3\n", r"car\.toml: geometry: must be a table"),
    ],
)
def test_geometry_errors(tmp_path, extra, match):
    # TOML: a bare key after the last table belongs to it, so put `geometry = 3` first
    text = extra + BASE if extra.startswith("geometry =") else BASE + "\n" + extra
    p = tmp_path / "car.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_car(p)
