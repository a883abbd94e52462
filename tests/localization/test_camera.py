"""Camera model: pixels to bearings and back, projection, ball size and distance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from localization.camera import CameraModel


@settings(max_examples=60, deadline=None)
@given(
    u=st.floats(0, 640),
    v=st.floats(0, 480),
    pitch=st.floats(-30, 30),
    yaw=st.floats(-45, 45),
    fov=st.floats(40, 100),
)
def test_pixel_bearing_pixel_round_trip(u: float, v: float, pitch: float, yaw: float, fov: float):
    camera = CameraModel(fov_deg=fov, pitch_deg=pitch, yaw_deg=yaw)
    bearing = camera.pixel_to_bearing(np.array([[u, v]]))
    back = camera.bearing_to_pixel(bearing)
    assert np.allclose(back, [[u, v]], atol=1e-6)


def test_centre_pixel_looks_along_the_optical_axis():
    camera = CameraModel(pitch_deg=-10.0, yaw_deg=20.0)
    az, el = camera.pixel_to_bearing(np.array([[320.0, 240.0]]))[0]
    assert math.degrees(az) == pytest.approx(20.0)
    assert math.degrees(el) == pytest.approx(-10.0)


def test_left_of_the_image_is_positive_azimuth_and_top_is_up():
    camera = CameraModel(k1=0.0, k2=0.0)  # a pinhole: the corner is half the field of view
    az, el = camera.pixel_to_bearing(np.array([[0.0, 0.0]]))[0]
    assert math.degrees(az) == pytest.approx(30.0)  # half the horizontal field of view
    assert el > 0


def test_projection_of_rays_lands_on_their_pixels():
    camera = CameraModel(pitch_deg=5.0, fx=500.0, fy=510.0, cx=300.0, cy=250.0)
    rng = np.random.default_rng(3)
    uv = rng.uniform([0, 0], [640, 480], (20, 2))
    points = camera.position + 3.0 * camera.pixel_to_ray(uv)
    projected, depth = camera.rover_to_pixel(points)
    assert np.allclose(projected, uv, atol=1e-9)
    assert (depth > 0).all()


def test_ball_distance_inverts_apparent_radius():
    camera = CameraModel()
    distance = np.linspace(0.3, 15.0, 30)
    radius = camera.sphere_radius_px(distance, 0.2)
    assert np.allclose(camera.sphere_distance(radius, 0.2), distance)
    assert np.all(np.diff(radius) < 0)  # farther looks smaller


def test_bad_camera_is_refused():
    with pytest.raises(ValueError, match="fov_deg"):
        CameraModel(fov_deg=0.0)


def test_lens_distortion_round_trips_and_bends_towards_the_centre():
    camera = CameraModel(k1=-0.08, k2=0.01)
    rng = np.random.default_rng(4)
    normalized = rng.uniform(-0.7, 0.7, (50, 2))
    bent = camera.distort(normalized)
    assert np.allclose(camera.undistort(bent), normalized, atol=1e-9)
    assert (np.linalg.norm(bent, axis=1) < np.linalg.norm(normalized, axis=1)).all()  # barrel


def test_distorted_projection_lands_on_the_pixels_its_rays_came_from():
    camera = CameraModel(k1=-0.08, k2=0.01, pitch_deg=3.0)
    uv = np.random.default_rng(5).uniform([0, 0], [640, 480], (30, 2))
    projected, _ = camera.rover_to_pixel(camera.position + 2.0 * camera.pixel_to_ray(uv))
    assert np.allclose(projected, uv, atol=1e-6)
