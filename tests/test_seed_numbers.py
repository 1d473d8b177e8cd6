"""The seed's worked numbers (CONVENTIONS), through the public API and `rasterjit info`."""
import json
import math

import numpy as np
import pytest

import rasterjit as rj
from rasterjit import pipeline as pl
from rasterjit.info import describe

from helpers import run_cli

SQ2, SQ3, SQ6 = math.sqrt(2), math.sqrt(3), math.sqrt(6)
EXPECTED_T = np.array([
    [-1 / SQ2, 1 / SQ2, 0, 0],
    [-(1 / SQ3) / SQ2, -(1 / SQ3) / SQ2, SQ6 / 3, 0],
    [-(SQ6 / 3) / SQ2, -(SQ6 / 3) / SQ2, -1 / SQ3, 200 * SQ3],
    [0, 0, 0, 1]])
TOP_SHADOWS = [(24.444444, -134.444444), (246.666667, -134.444444),
               (246.666667, 87.777778), (24.444444, 87.777778)]


def test_camera_angles_of_the_seed():
    a = pl.camera_angles((200, 200, 200))
    assert a.cos_theta == pytest.approx(1 / SQ2) and a.sin_theta == pytest.approx(1 / SQ2)
    assert a.cos_phi == pytest.approx(1 / SQ3) and a.sin_phi == pytest.approx(SQ6 / 3)
    assert a.rho == pytest.approx(200 * SQ3)


def test_T_of_the_seed():
    T = pl.world_to_viewer((200, 200, 200))
    np.testing.assert_allclose(T, EXPECTED_T, atol=1e-12)
    # the camera maps to the viewer origin, the world origin to (0, 0, rho)
    np.testing.assert_allclose(pl.to_viewer(T, [200, 200, 200]), [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(pl.to_viewer(T, [0, 0, 0]), [0, 0, 200 * SQ3], atol=1e-12)


def test_T_third_row_is_not_the_course_sample_defect():
    # x_e != y_e: the defective row (-sin(phi)cos(theta) for y, -cos(theta) for z) differs
    E = (300.0, 100.0, 50.0)
    T = pl.world_to_viewer(E)
    np.testing.assert_allclose(pl.to_viewer(T, E), [0, 0, 0], atol=1e-9)
    a = pl.camera_angles(E)
    assert T[2, 1] == pytest.approx(-a.sin_phi * a.sin_theta)
    assert T[2, 2] == pytest.approx(-a.cos_phi)


def test_camera_on_the_z_axis_takes_theta_zero():
    a = pl.camera_angles((0, 0, 5))
    assert (a.sin_theta, a.cos_theta, a.sin_phi, a.cos_phi) == (0.0, 1.0, 0.0, 1.0)
    T = pl.world_to_viewer((0, 0, 5))
    np.testing.assert_allclose(pl.to_viewer(T, [0, 0, 5]), [0, 0, 0], atol=1e-12)


def test_lambda_and_shadow_point_of_the_seed():
    P, Ps = np.array([[100.0, 100.0, 110.0]]), (-20.0, 110.0, 200.0)
    lam = pl.shadow_lambda(P, Ps)
    assert lam[0] == pytest.approx(-11 / 9, rel=1e-15)
    R, casts = pl.shadow_point(P, Ps, lam)
    assert casts[0]
    np.testing.assert_allclose(R[0], [246.666667, 87.777778, 0], atol=1e-6)


def test_four_top_corner_shadows_of_the_seed_cube():
    top = pl.cube_vertices((0, 0, 10), (100, 100, 110))[4:]
    R, casts = pl.shadow_point(top, (-20, 110, 200), pl.shadow_lambda(top, (-20, 110, 200)))
    assert casts.all()
    np.testing.assert_allclose(R[:, :2], TOP_SHADOWS, atol=1e-6)
    # and the shadow polygon on the ground is the hull of the eight shadow points
    square = pl.ground_corners(rj.Ground(size=2000))[:, :2]
    poly = pl.ground_shadow_polygon((0, 0, 10), (100, 100, 110), np.array([-20, 110, 200.0]), square)
    xs, ys = poly[:, 0], poly[:, 1]
    assert xs.min() == pytest.approx(1.0526315789, abs=1e-6)  # bottom corners, lambda = -1/19
    assert xs.max() == pytest.approx(246.666667, abs=1e-6)
    assert ys.min() == pytest.approx(-134.444444, abs=1e-6)
    assert ys.max() == pytest.approx(99.4736842, abs=1e-6)


def test_diffuse_of_the_seed():
    I = pl.diffuse(np.array([[100.0, 100.0, 110.0]]), (0, 0, 1), (0.8, 0, 0), (-20, 110, 200))
    assert I[0, 0] == pytest.approx(0.8 * 90 / math.sqrt(22600) / 22600, rel=1e-12)
    assert I[0, 0] == pytest.approx(2.119e-5, rel=1e-3)
    assert I[0, 1] == I[0, 2] == 0.0


def test_diffuse_is_zero_on_faces_turned_away():
    I = pl.diffuse(np.array([[100.0, 100.0, 110.0]]), (0, 0, -1), (0.8, 0.5, 0.5), (-20, 110, 200))
    assert (I == 0).all()


def _check_description(d):
    np.testing.assert_allclose(np.array(d["T"]), EXPECTED_T, atol=1e-9)
    v = [x for x in d["vertices"] if x["world"] == [100.0, 100.0, 110.0]]
    assert len(v) == 1
    assert v[0]["cube"] == 1
    assert v[0]["lambda"] == pytest.approx(-11 / 9)
    np.testing.assert_allclose(v[0]["shadow"], [246.666667, 87.777778, 0], atol=1e-6)
    tops = [x for x in d["vertices"] if x["world"][2] == 110.0]
    np.testing.assert_allclose([x["shadow"][:2] for x in tops], TOP_SHADOWS, atol=1e-6)
    top = [f for f in d["faces"] if f["cube"] == 1 and f["face"] == "top"][0]
    assert top["normal"] == [0.0, 0.0, 1.0] and top["visible"]
    corner = [c for c in top["corners"] if c["world"] == [100.0, 100.0, 110.0]][0]
    assert corner["intensity"][0] == pytest.approx(2.119e-5, rel=1e-3)
    bottom = [f for f in d["faces"] if f["cube"] == 1 and f["face"] == "bottom"][0]
    assert not bottom["visible"]
    # the projected vertex lands where the screen mapping says
    s = d["screen"]["scale"]
    x_p, y_p = v[0]["projected"]
    assert v[0]["pixel"] == pytest.approx([80 + s * x_p, 64 - s * y_p])


def test_describe_has_the_seed_numbers(demo):
    _check_description(describe(demo))


def test_info_json_cli_has_the_seed_numbers(tmp_path, demo):
    path = tmp_path / "seed.toml"
    rj.save_scene(demo, path)
    r = run_cli("info", str(path), "--json")
    assert r.returncode == 0, r.stderr
    _check_description(json.loads(r.stdout))
    r = run_cli("info", str(path))
    assert r.returncode == 0 and "-1.2222" in r.stdout and "246.6667" in r.stdout
