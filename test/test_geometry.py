"""sphere_box_proximity: signed sphere-to-box distance, normal and witness point, vectorised.

Checked with hand-computed values: spheres outside the box in the face, edge and corner
regions are at centre-to-surface distance minus radius, the normal is the unit vector from the
witness point to the centre and the witness point lies on the surface; a touching sphere is at
distance 0; a centre inside the box is pushed out through the nearest face; many spheres at
once give what each gives alone (the simulator's compiled form: test_narrow_phase).
"""

import numpy as np
import pytest

from space_id_common.geometry import sphere_box_proximity

SIZE = np.array([2.0, 3.0, 4.0])


def _one(center, radius: float):
    result = sphere_box_proximity(np.array([center], float), np.array([radius]), SIZE)
    return float(result.distance[0]), result.normal[0], result.point[0]


def _on_surface(point: np.ndarray, size: np.ndarray) -> bool:
    inside = np.all(point >= -1e-12) and np.all(point <= size + 1e-12)
    on_face = np.any(np.isclose(point, 0.0, atol=1e-12) | np.isclose(point, size, atol=1e-12))
    return bool(inside and on_face)


@pytest.mark.parametrize(('center', 'radius', 'distance', 'point'), [
    # face regions: straight out of one face
    ((1.0, 1.5, 5.0), 0.5, 0.5, (1.0, 1.5, 4.0)),
    ((-0.75, 2.0, 1.0), 0.25, 0.5, (0.0, 2.0, 1.0)),
    ((0.5, 3.4, 3.9), 0.1, 0.3, (0.5, 3.0, 3.9)),
    # edge regions: beyond two faces, closest to an edge
    ((3.0, 1.0, 5.0), 0.5, np.sqrt(2.0) - 0.5, (2.0, 1.0, 4.0)),
    ((1.2, -3.0, -4.0), 1.0, 4.0, (1.2, 0.0, 0.0)),
    # corner regions: beyond three faces, closest to a vertex
    ((-1.0, -2.0, 6.0), 0.5, 2.5, (0.0, 0.0, 4.0)),
    ((4.0, 6.0, 10.0), 2.0, 5.0, (2.0, 3.0, 4.0)),
])
def test_an_outside_sphere_is_at_centre_to_surface_distance_minus_its_radius(
        center, radius, distance, point):
    d, normal, witness = _one(center, radius)
    assert d == pytest.approx(distance, abs=1e-12)
    np.testing.assert_allclose(witness, point, atol=1e-12)
    assert _on_surface(witness, SIZE)
    assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-12)
    towards = np.asarray(center) - witness
    np.testing.assert_allclose(normal, towards / np.linalg.norm(towards), atol=1e-12)
    # the centre is at distance + radius from the witness point, along the normal
    np.testing.assert_allclose(witness + (d + radius) * normal, center, atol=1e-12)


def test_a_sphere_touching_a_face_is_at_distance_zero_and_a_deeper_one_is_negative():
    d, normal, point = _one((1.0, 1.5, 4.3), 0.3)
    assert d == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(normal, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(point, [1.0, 1.5, 4.0], atol=1e-12)
    d, normal, _ = _one((1.0, 1.5, 4.1), 0.3)
    assert d == pytest.approx(-0.2, abs=1e-12)
    np.testing.assert_allclose(normal, [0.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize(('center', 'normal', 'depth', 'point'), [
    ((0.3, 1.5, 2.0), (-1.0, 0.0, 0.0), 0.3, (0.0, 1.5, 2.0)),
    ((1.8, 1.5, 2.0), (1.0, 0.0, 0.0), 0.2, (2.0, 1.5, 2.0)),
    ((1.0, 0.4, 2.0), (0.0, -1.0, 0.0), 0.4, (1.0, 0.0, 2.0)),
    ((1.0, 2.9, 2.0), (0.0, 1.0, 0.0), 0.1, (1.0, 3.0, 2.0)),
    ((1.0, 1.5, 0.05), (0.0, 0.0, -1.0), 0.05, (1.0, 1.5, 0.0)),
    ((0.9, 1.6, 3.5), (0.0, 0.0, 1.0), 0.5, (0.9, 1.6, 4.0)),
])
def test_a_centre_inside_the_box_is_pushed_out_through_the_nearest_face(
        center, normal, depth, point):
    radius = 0.25
    d, n, witness = _one(center, radius)
    np.testing.assert_allclose(n, normal, atol=0)
    assert d == pytest.approx(-depth - radius, abs=1e-12)
    np.testing.assert_allclose(witness, point, atol=1e-12)
    assert _on_surface(witness, SIZE)
    # the witness point is on the face the normal points out of
    np.testing.assert_allclose(witness - depth * np.asarray(normal), center, atol=1e-12)


def test_a_centre_exactly_on_a_face_is_at_minus_its_radius_with_the_outward_normal():
    d, normal, point = _one((2.0, 1.0, 1.0), 0.1)
    assert d == pytest.approx(-0.1, abs=1e-12)
    np.testing.assert_allclose(normal, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(point, [2.0, 1.0, 1.0])


def test_many_spheres_at_once_give_what_each_gives_alone():
    rng = np.random.default_rng(7)
    centers = rng.uniform(-0.8, 0.8, (200, 3)) * SIZE + 0.5 * SIZE
    radii = rng.uniform(0.01, 0.5, 200)
    inside = np.all((centers > 0) & (centers < SIZE), axis=1)
    assert 10 < inside.sum() < 190, 'the batch mixes inside and outside centres'
    batch = sphere_box_proximity(centers, radii, SIZE)
    assert batch.distance.shape == (200,)
    assert batch.normal.shape == batch.point.shape == (200, 3)
    for i in range(len(centers)):
        alone = sphere_box_proximity(centers[i:i + 1], radii[i:i + 1], SIZE)
        np.testing.assert_allclose(batch.distance[i], alone.distance[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(batch.normal[i], alone.normal[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(batch.point[i], alone.point[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(batch.normal, axis=1), 1.0, atol=1e-12)
    assert all(_on_surface(p, SIZE) for p in batch.point)
    # inside centres are deeper than their radius; outside ones are not
    assert np.all(batch.distance[inside] < -radii[inside])
    assert np.all(batch.distance[~inside] >= -radii[~inside])
    # outside, the distance is the Euclidean distance to the box minus the radius
    outside = centers[~inside]
    gap = np.linalg.norm(np.maximum(0.0, np.maximum(-outside, outside - SIZE)), axis=1)
    np.testing.assert_allclose(batch.distance[~inside], gap - radii[~inside], atol=1e-12)

