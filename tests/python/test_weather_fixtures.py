"""The weather fixtures are what their generator writes with the real encoder.

tests/fixtures/weather/make_weather.py is run here into a temporary folder with ecCodes
(pinned in requirements-test.txt): the soundings and the probe table must equal the committed
ones byte for byte, the GRIB2 files must decode (with ecCodes) to the committed files' values
in both packings, and balloon-sitl must fly the freshly written GRIB2 forecast.
"""

from __future__ import annotations

import json
import subprocess
import sys

import eccodes
import pytest


def decode(path):
    """(shortName, level, step, packingType, values) of every message, with ecCodes."""
    out = []
    with open(path, "rb") as f:
        while True:
            h = eccodes.codes_grib_new_from_file(f)
            if h is None:
                return out
            out.append((
                eccodes.codes_get(h, "shortName"),
                eccodes.codes_get(h, "level"),
                eccodes.codes_get(h, "step"),
                eccodes.codes_get(h, "packingType"),
                eccodes.codes_get_values(h),
            ))
            eccodes.codes_release(h)


@pytest.fixture(scope="module")
def generated(tmp_path_factory, repo_root):
    out = tmp_path_factory.mktemp("weather")
    subprocess.run([sys.executable, repo_root / "tests/fixtures/weather/make_weather.py", out], check=True, capture_output=True)
    return out


def test_text_fixtures_are_the_generators_output(generated, fixtures_dir):
    for name in ["sounding_standard.txt", "sounding_warm10.txt", "sounding_east20.txt", "sounding_east5.txt", "gfs_probes.json"]:
        assert (generated / name).read_bytes() == (fixtures_dir / "weather" / name).read_bytes(), name


@pytest.mark.parametrize("name,packing", [("gfs_simple.grib2", "grid_simple"), ("gfs_complex.grib2", "grid_complex_spatial_differencing")])
def test_grib_fixtures_decode_to_the_generators_values(generated, fixtures_dir, name, packing):
    fresh, committed = decode(generated / name), decode(fixtures_dir / "weather" / name)
    assert len(fresh) == len(committed) == 4 * 12 * 4
    for a, b in zip(fresh, committed):
        assert a[:4] == b[:4]
        assert a[3] == packing
        assert max(abs(x - y) for x, y in zip(a[4], b[4])) < 1e-3, a[:3]


@pytest.mark.timeout(120)
def test_sitl_flies_the_freshly_written_forecast(generated, balloon_bin, repo_root, tmp_path):
    out = tmp_path / "out"
    r = subprocess.run(
        [balloon_bin("balloon-sitl"), "mission/profile_event.waypoints", "--in-process", "--no-plots", "--weather", generated / "gfs_complex.grib2", "--out", out],
        cwd=repo_root, capture_output=True, text=True, timeout=110,
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is True
    assert summary["extra"]["weather"]["kind"] == "grib2 forecast field"
    track = json.loads((out / "track.geojson").read_text())
    end = track["features"][0]["geometry"]["coordinates"][-1]
    # The field's westerlies carry it east of the launch at 116 E.
    assert end[0] > 117.0, end
