"""Scanned (imprecise) objects: the depth-sensor noise model's statistics, holes, watertight resurfacing."""

import numpy as np
import pytest
import trimesh
from test_objects_models import mujoco_mass_properties, points_in_hulls

from mrjax.models import load_object
from mrjax.models._scan import ScanParams, kinect_sigma, scan_object


def normal_displacement(scanned):
    """Displacement of each scanned vertex from its precise counterpart along the precise vertex normal,
    with the normals recomputed here by trimesh from the precise remeshed surface."""
    precise = trimesh.Trimesh(scanned.scan.precise_vertices, scanned.mesh.faces, process=False)
    return np.sum((scanned.mesh.vertices - precise.vertices) * precise.vertex_normals, axis=1), precise


@pytest.mark.parametrize("name", ["box", "sphere", "table_1.9kg"])
def test_scanned_object_is_a_valid_rigid_body(name):
    s, o = load_object(name, scanned=True, seed=0), load_object(name)
    assert s.scanned and s.name == name + "_scanned" and s is load_object(name + "_scanned")
    assert s.mesh.is_watertight and s.mass == o.mass and not s.primitives
    mass, com, principal = mujoco_mass_properties(s.mesh, s.mass / s.volume)
    assert mass == pytest.approx(s.mass, rel=1e-6) and np.abs(com).max() < 1e-6
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(s.inertia)), principal, rtol=1e-4)
    # both frames refer to the same model frame: the COMs agree to a few millimetres, volumes to a few percent
    assert np.linalg.norm(s.T_model_obj[:3, 3] - o.T_model_obj[:3, 3]) < 0.01
    assert s.volume == pytest.approx(o.volume, rel=0.06)
    # convex collision parts cover the reconstructed surface
    assert 1 <= len(s.collision_meshes) <= 20 and all(m.is_convex for m in s.collision_meshes)
    pts, _ = trimesh.sample.sample_surface(s.mesh, 3000, seed=3)
    assert points_in_hulls(pts, s.collision_meshes, tol=3e-3).mean() > 0.995


@pytest.mark.parametrize("name", ["box", "table_1.9kg"])
def test_noise_statistics_match_the_model(name):
    s = load_object(name, scanned=True, seed=0)
    sc = s.scan
    d_n, _ = normal_displacement(s)
    seen = sc.seen
    z = d_n[seen] / sc.sigma_n[seen]
    # normalised normal displacement is N(0, 1) marginally: mean square ~ 1, mean |d| ~ sqrt(2/pi) sigma
    assert np.mean(z**2) == pytest.approx(1.0, abs=0.1)
    assert abs(np.mean(z)) < 0.1
    assert np.mean(np.abs(d_n[seen])) == pytest.approx(np.sqrt(2 / np.pi) * np.mean(sc.sigma_n[seen]), rel=0.1)
    # millimetre-level noise, as a Kinect at ~1 m
    assert 0.3e-3 < np.mean(sc.sigma_n[seen]) < 3e-3


def test_noise_grows_with_depth():
    box = load_object("box")
    near = scan_object(box, seed=0, params=ScanParams(distance=0.7))
    far = scan_object(box, seed=0, params=ScanParams(distance=2.0))
    ratio = np.median(far.scan.sigma_n[far.scan.seen]) / np.median(near.scan.sigma_n[near.scan.seen])
    sz_near, _ = kinect_sigma(np.array([0.7]), np.array([0.5]))
    sz_far, _ = kinect_sigma(np.array([2.0]), np.array([0.5]))
    assert ratio > 1.5 and ratio == pytest.approx(sz_far[0] / sz_near[0], rel=0.35)
    d_near, _ = normal_displacement(near)
    d_far, _ = normal_displacement(far)
    assert np.std(d_far[far.scan.seen]) > 1.5 * np.std(d_near[near.scan.seen])


def test_holes_on_the_underside_and_raw_mesh():
    s = load_object("box", scanned=True, seed=0)
    sc = s.scan
    _, precise = normal_displacement(s)
    n = precise.vertex_normals
    # cameras 30 degrees above: the bottom face is never seen, the top face always
    assert not sc.seen[n[:, 2] < -0.99].any()
    assert sc.seen[n[:, 2] > 0.99].all()
    assert 0.5 < sc.seen.mean() < 0.95
    assert not sc.raw_mesh.is_watertight and len(sc.raw_mesh.faces) < len(s.mesh.faces)
    # the sensor never sees a grazing surface: every seen vertex faces at least one camera within max_incidence_deg
    cams = sc.camera_positions
    rays = sc.precise_vertices[:, None, :] - cams[None]
    cosang = -np.sum(rays / np.linalg.norm(rays, axis=2, keepdims=True) * n[:, None], axis=2)
    assert np.all(cosang[sc.seen].max(axis=1) > np.cos(np.deg2rad(sc.params.max_incidence_deg)) - 1e-9)


def test_normal_noise():
    s = load_object("table_1.9kg", scanned=True, seed=0)
    precise = trimesh.Trimesh(s.scan.precise_vertices, s.mesh.faces, process=False)
    seen_faces = np.all(s.scan.seen[s.mesh.faces], axis=1)
    cos = np.sum(s.mesh.face_normals * precise.face_normals, axis=1)[seen_faces]
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert 1.0 < np.median(ang) < 25.0


def test_deterministic_for_a_seed_and_noise_free_limit():
    box = load_object("box")
    a = scan_object(box, seed=5)
    b = scan_object(box, seed=5)
    c = scan_object(box, seed=6)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.abs(a.mesh.vertices - c.mesh.vertices).max() > 1e-4
    clean = scan_object(box, seed=0, params=ScanParams(noise_scale=0.0))
    seen = clean.scan.seen
    np.testing.assert_allclose(clean.mesh.vertices[seen], clean.scan.precise_vertices[seen], atol=1e-12)


def test_convex_split_of_a_non_convex_part():
    """A part far from convex (the whole aeroplane kept as one part) is cut into nearly convex hulls that cover it."""
    from mrjax.models._primitives import convex_parts_from_labels, fit_primitives

    obj = load_object("aeroplane")
    dec = fit_primitives(obj.mesh, min_iou=0.3)  # accepts the whole aeroplane as one (bad) primitive
    assert dec.n_parts == 1
    one_hull = trimesh.convex.convex_hull(obj.mesh.vertices).volume
    parts = convex_parts_from_labels(obj.mesh, dec)
    assert len(parts) >= 3 and all(p.is_convex for p in parts)
    total = sum(p.volume for p in parts)
    assert total < 0.5 * one_hull and total >= obj.volume * 0.99
    pts, _ = trimesh.sample.sample_surface(obj.mesh, 2000, seed=4)
    assert points_in_hulls(pts, parts, tol=1e-3).mean() > 0.995


def test_remeshed_surface_warns_when_the_boolean_union_comes_back_simplified(monkeypatch):
    """manifold3d >= 4 merges coplanar triangles of a union; the scanned surface would then be slivers: warn."""
    from mrjax.models import _scan

    obj = load_object("table_1.9kg")
    coarse = trimesh.boolean.union([p.mesh() for p in obj.primitives], engine="manifold")  # what a simplified union looks like
    monkeypatch.setattr(_scan.trimesh.boolean, "union", lambda parts, engine=None: coarse)
    with pytest.warns(RuntimeWarning, match="manifold3d"):
        _scan.remeshed_surface(obj, 0.05)
