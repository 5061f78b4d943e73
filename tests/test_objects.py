"""Analytic objects: surface frames, exact signed distances, gradients, poses, validation.

References are independent of graspjax.model.objects wherever possible: closed forms for the
sphere, hand-picked points for the box and the cylinder, scipy least squares over the surface
parametrization and exact offsets along the normal (Blaschke's rolling-ball theorem) for the
ellipsoid, central finite differences in float64 for every derivative.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import least_squares

import graspjax as gj

# Named tolerances [m] (objects are a few cm).
_DIST_TOL = 1e-12  # exact distance formulas, float64
_FD_TOL = 1e-7  # central finite differences with step _FD_STEP
_FD_STEP = 1e-6
_TOL_SAME = 1e-15  # exact values, and the same arithmetic (posed vs local, jit vs eager, batching)
_TOL_UNIT = 1e-14  # unit normals and distances of posed objects (a few roundings)
_TOL_ORTHONORMAL = 1e-13  # frames: RᵀR = I, det R = 1, n ⟂ t, o = n × t; on-surface ellipsoid points
_TOL_FORMULA = 1e-12  # normals and coordinate round trips against their closed forms
_FD_TOL_FRAME = 1e-9  # surface-frame Jacobians against central differences (step 1e-5)
_TOL_SCIPY = 1e-9  # ellipsoid closest points against SciPy's least squares
_TOL_SCIPY_NORMAL = 1e-7  # ... and their normals
_FD_RTOL_HESSIAN = 1e-6  # sd Hessian against central differences of the gradient, relative to its largest entry
_TOL_SYMMETRIC = 1e-9  # the Hessian is symmetric
_RTOL_SD = 1e-13  # signed distances of points placed at known distances (relative part)
_TOL_F32 = 1e-7  # float32 rotations against float64
_TOL_F32_DIST = 2e-7  # [m] float32 signed distances against float64
_RTOL_VOLUME = 1e-14  # volumes against their formulas

_ANGLES = np.array([0.3, -0.7, 1.1])  # X-Y-Z fixed angles of the posed objects
_POSITION = np.array([0.01, -0.02, 0.03])

# The thesis' cylinder (⌀4 cm × 15 cm) and companions, all rotated and translated.
OBJECTS = {
    "cylinder": gj.cylinder(0.02, 0.15, position=_POSITION, orientation=_ANGLES),
    "sphere": gj.sphere(0.02, position=_POSITION, orientation=_ANGLES),
    "box": gj.box((0.01, 0.02, 0.03), position=_POSITION, orientation=_ANGLES),
    "ellipsoid": gj.ellipsoid((0.03, 0.012, 0.02), position=_POSITION, orientation=_ANGLES),
}
PARAMETRIZED = ("cylinder", "sphere", "ellipsoid")

# Jit once, reuse everywhere (objects of one type and inputs of one shape share a compile).
sd_jit = jax.jit(gj.signed_distance)
normal_jit = jax.jit(gj.model.surfaces.surface_normal)
closest_jit = jax.jit(gj.model.surfaces.closest_surface_point)
frame_jit = jax.jit(gj.surface_frame)
sd_grad_jit = jax.jit(jax.vmap(jax.grad(gj.signed_distance, argnums=1), in_axes=(None, 0)))
sd_grad_obj_jit = jax.jit(jax.grad(gj.signed_distance, argnums=0))
frame_jac_jit = jax.jit(jax.vmap(jax.jacfwd(gj.surface_frame, argnums=1), in_axes=(None, 0)))
point_jit = jax.jit(gj.model.surfaces.surface_point)
coords_jit = jax.jit(gj.model.surfaces.surface_coordinates)
coords_jac_jit = jax.jit(jax.vmap(jax.jacfwd(gj.model.surfaces.surface_coordinates, argnums=1), in_axes=(None, 0)))
sd_hess_jit = jax.jit(jax.vmap(jax.hessian(gj.signed_distance, argnums=1), in_axes=(None, 0)))


def _R(obj):
    return np.asarray(obj.rotation)


def _to_local(obj, p_world):
    return (np.asarray(p_world) - np.asarray(obj.position)) @ _R(obj)  # rows: Rᵀ (p - c)


def _to_world(obj, p_object):
    return np.asarray(obj.position) + np.asarray(p_object) @ _R(obj).T


def _coords_batch(name, rng, n=6):
    """Random surface coordinates plus the special ones (cap rims / both poles)."""
    if name == "cylinder":
        h = 0.5 * float(OBJECTS[name].height)
        rand = np.stack([rng.uniform(-h, h, n), rng.uniform(-np.pi, np.pi, n)], -1)
        special = np.array([[h, 0.4], [-h, -2.0], [0.0, np.pi]])
    else:
        rand = np.stack([rng.uniform(0, np.pi, n), rng.uniform(-np.pi, np.pi, n)], -1)
        special = np.array([[0.0, 0.7], [np.pi, -1.2], [np.pi / 2, 0.0]])
    return np.concatenate([rand, special])


def _ellipsoid_reference(a, p_object):
    """Signed distance and closest point by least squares over polar coordinates (θ, φ),
    multi-start from a grid, with the pole on local y and again on local x (so that one of
    the two parametrizations is regular at the solution)."""
    a = np.asarray(a)

    def point(x, perm):
        th, ph = x[..., 0], x[..., 1]
        u = np.stack([np.sin(th) * np.cos(ph), np.cos(th), -np.sin(th) * np.sin(ph)], -1)
        return a * u[..., perm]

    th, ph = np.meshgrid(np.linspace(0, np.pi, 61), np.linspace(-np.pi, np.pi, 121), indexing="ij")
    grid = np.stack([th.ravel(), ph.ravel()], -1)
    best = None
    for perm in ([0, 1, 2], [1, 0, 2]):
        starts = grid[np.argsort(np.linalg.norm(point(grid, perm) - p_object, axis=-1))[:3]]
        for x0 in starts:
            sol = least_squares(lambda x: point(x, perm) - p_object, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
            d = np.linalg.norm(point(sol.x, perm) - p_object)
            if best is None or d < best[0]:
                best = (d, point(sol.x, perm))
    inside = np.sum((p_object / a) ** 2) < 1.0
    return (-best[0] if inside else best[0]), best[1]


# --- surface coordinates and contact frames -------------------------------------------------


@pytest.mark.parametrize("name", PARAMETRIZED)
def test_surface_frame_on_surface_orthonormal_and_normal(name, rng):
    obj = OBJECTS[name]
    coords = _coords_batch(name, rng)
    p_world, R_world_contact = (np.asarray(x) for x in frame_jit(obj, coords))
    p_object = _to_local(obj, p_world)
    n, t, o = (R_world_contact[..., :, k] for k in range(3))

    # On the surface, by an independent implicit equation, and by the signed distance.
    if name == "cylinder":
        np.testing.assert_allclose(np.hypot(p_object[:, 0], p_object[:, 2]), float(obj.radius), atol=_DIST_TOL)
        np.testing.assert_allclose(p_object[:, 1], coords[:, 0], atol=_DIST_TOL)
        n_expected = -np.stack([np.cos(coords[:, 1]), 0 * coords[:, 1], -np.sin(coords[:, 1])], -1) @ _R(obj).T
        np.testing.assert_allclose(t, np.broadcast_to(_R(obj)[:, 1], t.shape), atol=_TOL_UNIT)  # the axis
    elif name == "sphere":
        np.testing.assert_allclose(np.linalg.norm(p_object, axis=-1), float(obj.radius), atol=_DIST_TOL)
        n_expected = -p_object @ _R(obj).T / float(obj.radius)
    else:
        a = np.asarray(obj.semi_axes)
        np.testing.assert_allclose(np.sum((p_object / a) ** 2, -1), 1.0, atol=_TOL_ORTHONORMAL)
        g = p_object / a**2
        n_expected = -(g / np.linalg.norm(g, axis=-1, keepdims=True)) @ _R(obj).T
    np.testing.assert_allclose(np.asarray(sd_jit(obj, p_world)), 0.0, atol=_DIST_TOL)

    # Frame: orthonormal, right-handed, n̂ the inward normal = -∇sd, t̂ tangent, ô = n̂ × t̂.
    eye = np.broadcast_to(np.eye(3), R_world_contact.shape)
    np.testing.assert_allclose(np.swapaxes(R_world_contact, -1, -2) @ R_world_contact, eye, atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(np.linalg.det(R_world_contact), 1.0, atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(n, n_expected, atol=_TOL_FORMULA)
    smooth = slice(None) if name != "cylinder" else slice(0, -3)  # the rims are edges of the solid
    np.testing.assert_allclose(n[smooth], -np.asarray(sd_grad_jit(obj, p_world))[smooth], atol=_TOL_FORMULA)
    np.testing.assert_allclose(n[smooth], np.asarray(normal_jit(obj, p_world))[smooth], atol=_TOL_FORMULA)
    np.testing.assert_allclose(np.sum(n * t, -1), 0.0, atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(o, np.cross(n, t), atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(np.asarray(closest_jit(obj, p_world)), p_world, atol=_DIST_TOL)
    np.testing.assert_allclose(np.asarray(point_jit(obj, coords)), p_world, atol=_TOL_SAME)


@pytest.mark.parametrize("name", PARAMETRIZED)
def test_surface_frame_is_smooth_including_poles(name, rng):
    """jacfwd of (p, R) equals central differences in the coordinates; t̂ ∥ ∂p/∂θ (or ∂p/∂h)."""
    obj = OBJECTS[name]
    coords = _coords_batch(name, rng, n=3)
    jac_p, jac_R = (np.asarray(x) for x in frame_jac_jit(obj, coords))  # (n, 3, 2), (n, 3, 3, 2)
    eps = 1e-5
    for k in range(2):
        step = np.zeros(2)
        step[k] = eps
        p_plus, R_plus = frame_jit(obj, coords + step)
        p_minus, R_minus = frame_jit(obj, coords - step)
        fd_p = (np.asarray(p_plus) - np.asarray(p_minus)) / (2 * eps)
        fd_R = (np.asarray(R_plus) - np.asarray(R_minus)) / (2 * eps)
        # Truncation error ~eps² (1e-10 for the unit-scale frame), rounding ~1e-16/eps.
        np.testing.assert_allclose(jac_p[..., k], fd_p, atol=_FD_TOL_FRAME)
        np.testing.assert_allclose(jac_R[..., k], fd_R, atol=_FD_TOL_FRAME)
    # The tangent is the normalized first coordinate derivative, poles included.
    _, R_world_contact = frame_jit(obj, coords)
    d0 = jac_p[..., 0]
    np.testing.assert_allclose(np.asarray(R_world_contact)[..., :, 1], d0 / np.linalg.norm(d0, axis=-1, keepdims=True), atol=_TOL_FORMULA)


@pytest.mark.parametrize("name", PARAMETRIZED)
def test_surface_coordinates_round_trip(name, rng):
    obj = OBJECTS[name]
    coords = _coords_batch(name, rng)[:-3]  # generic coordinates (no poles, φ inside (-π, π))
    back = np.asarray(coords_jit(obj, point_jit(obj, coords)))
    np.testing.assert_allclose(back, coords, atol=_TOL_FORMULA)
    # Off the surface: central projection (same height and angle on the cylinder).
    p_off = _to_world(obj, 1.7 * _to_local(obj, np.asarray(point_jit(obj, coords))))
    back = np.asarray(coords_jit(obj, p_off))
    if name == "cylinder":
        np.testing.assert_allclose(back[:, 0], 1.7 * coords[:, 0], atol=_TOL_FORMULA)
        np.testing.assert_allclose(back[:, 1], coords[:, 1], atol=_TOL_FORMULA)
    else:
        np.testing.assert_allclose(back, coords, atol=_TOL_FORMULA)
    # Never NaN, value and derivative, at the centre and on the axis.
    p = np.stack([np.asarray(obj.position), _to_world(obj, [0.0, 0.01, 0.0]), _to_world(obj, [0.0, -0.01, 0.0])])
    assert np.all(np.isfinite(np.asarray(coords_jit(obj, p)))) and np.all(np.isfinite(np.asarray(coords_jac_jit(obj, p))))


def test_box_has_no_surface_coordinates():
    with pytest.raises(TypeError, match="obj"):
        gj.surface_frame(OBJECTS["box"], np.zeros(2))


# --- signed distance against independent references -----------------------------------------


def test_sphere_signed_distance_analytic(rng):
    obj = OBJECTS["sphere"]
    p = _POSITION + rng.normal(size=(12, 3)) * 0.02
    p[0] = _POSITION  # the centre
    expected = np.linalg.norm(p - _POSITION, axis=-1) - 0.02
    np.testing.assert_allclose(np.asarray(sd_jit(obj, p)), expected, atol=_DIST_TOL)
    n = np.asarray(normal_jit(obj, p))
    np.testing.assert_allclose(n[1:], -(p[1:] - _POSITION) / np.linalg.norm(p[1:] - _POSITION, axis=-1, keepdims=True), atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(n[0], -_R(obj)[:, 0], atol=_TOL_SAME)  # documented fallback: local +x


# (point in the object frame, signed distance); box half extents (1, 2, 3).
_BOX_CASES = [
    ((0.0, 0.0, 0.0), -1.0),
    ((0.5, 0.0, 0.0), -0.5),
    ((0.0, -1.9, 0.0), -0.1),
    ((0.9, 1.9, 2.9), -0.1),
    ((1.0, 0.5, -0.3), 0.0),  # on a face
    ((2.0, 0.0, 0.0), 1.0),
    ((0.0, 0.0, -3.5), 0.5),
    ((2.0, 3.0, 0.0), np.sqrt(2.0)),  # beside an edge
    ((-2.0, -3.0, -4.0), np.sqrt(3.0)),  # beside a corner
    ((1.0, 2.0, 3.0), 0.0),  # a corner
    ((0.3, 2.4, -3.3), np.hypot(0.4, 0.3)),
]
# Cylinder radius 1, height 4 (caps at y = ±2).
_CYLINDER_CASES = [
    ((0.0, 0.0, 0.0), -1.0),
    ((0.3, 0.0, -0.4), -0.5),
    ((0.0, 1.9, 0.0), -0.1),
    ((0.6, 0.0, 0.8), 0.0),  # lateral surface
    ((0.0, -2.0, 0.5), 0.0),  # cap
    ((2.0, 0.0, 0.0), 1.0),
    ((0.0, 0.0, -3.0), 2.0),
    ((0.0, 3.0, 0.0), 1.0),  # above the cap, on the axis
    ((0.3, -2.5, 0.4), 0.5),  # below the cap, inside the radius
    ((2.0, 3.0, 0.0), np.sqrt(2.0)),  # beside the rim
    ((1.8, 2.5, -2.4), np.hypot(2.0, 0.5)),
]


@pytest.mark.parametrize("name", ["box", "cylinder"])
def test_box_and_cylinder_hand_picked(name):
    cases = _BOX_CASES if name == "box" else _CYLINDER_CASES
    local = gj.box((1.0, 2.0, 3.0)) if name == "box" else gj.cylinder(1.0, 4.0)
    posed = (gj.box if name == "box" else gj.cylinder)(
        *((local.half_extents,) if name == "box" else (local.radius, local.height)), position=_POSITION, orientation=_ANGLES
    )
    p_object = np.array([c[0] for c in cases])
    expected = np.array([c[1] for c in cases])
    np.testing.assert_allclose(np.asarray(sd_jit(local, p_object)), expected, atol=_TOL_UNIT)
    np.testing.assert_allclose(np.asarray(sd_jit(posed, _to_world(posed, p_object))), expected, atol=_TOL_UNIT)
    # Inside the normal is the nearest face's (points 1-3 of each table), outside (p - closest)/sd.
    n = np.asarray(normal_jit(local, p_object))
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=_TOL_UNIT)
    if name == "box":
        np.testing.assert_allclose(n[1:4], [[-1, 0, 0], [0, 1, 0], [-1, 0, 0]], atol=_TOL_SAME)
        np.testing.assert_allclose(n[4], [-1, 0, 0], atol=_TOL_SAME)
        np.testing.assert_allclose(n[7], -np.array([1, 1, 0]) / np.sqrt(2), atol=_TOL_SAME)
    else:
        np.testing.assert_allclose(n[1:4], [[-0.6, 0, 0.8], [0, -1, 0], [-0.6, 0, -0.8]], atol=_TOL_SAME)
        np.testing.assert_allclose(n[9], -np.array([1, 1, 0]) / np.sqrt(2), atol=_TOL_SAME)
    closest = np.asarray(closest_jit(local, p_object))
    np.testing.assert_allclose(np.asarray(sd_jit(local, closest)), 0.0, atol=_TOL_UNIT)
    np.testing.assert_allclose(np.linalg.norm(p_object - closest, axis=-1), np.abs(expected), atol=_TOL_UNIT)


def test_ellipsoid_against_scipy_minimization(rng):
    a = np.array([0.03, 0.012, 0.02])
    obj = gj.ellipsoid(a)
    p_object = np.concatenate(
        [
            rng.normal(size=(4, 3)) * a,  # inside and outside
            [[0.0, 0.0, 0.0]],  # the centre
            [[0.01, 0.0, 0.004]],  # inside, on the plane of the smallest axis (off-plane solution)
            [[0.01, -1e-9, 0.004]],  # 1 nm below that plane: one closest point, normal well defined
            [[0.025, 0.0, 0.0]],  # inside, on the longest axis (also off-axis solutions)
            [[0.0, 0.03, 0.0]],  # outside, on the shortest axis
            [[0.1, -0.05, 0.2]],  # far away
        ]
    )
    sd = np.asarray(sd_jit(obj, p_object))
    closest = np.asarray(closest_jit(obj, p_object))
    normal = np.asarray(normal_jit(obj, p_object))
    for i, p in enumerate(p_object):
        sd_ref, x_ref = _ellipsoid_reference(a, p)
        assert sd[i] == pytest.approx(sd_ref, abs=_DIST_TOL), (i, p)
        assert np.sign(sd[i]) == np.sign(np.sum((p / a) ** 2) - 1.0)
        if i not in (4, 5, 7):  # medial: two closest points (±y); the +side one is returned
            np.testing.assert_allclose(closest[i], x_ref, atol=_TOL_SCIPY)
            n_ref = x_ref / a**2
            np.testing.assert_allclose(normal[i], -n_ref / np.linalg.norm(n_ref), atol=_TOL_SCIPY_NORMAL)
        np.testing.assert_allclose(np.linalg.norm(p - closest[i]), abs(sd_ref), atol=_DIST_TOL)
    # The deterministic choice at the centre: the +side of the smallest axis.
    np.testing.assert_allclose(closest[4], [0.0, 0.012, 0.0], atol=_TOL_SAME)
    assert closest[5][1] > 0 and closest[6][1] < 0 and closest[7][1] > 0


def test_ellipsoid_exact_along_normals_extreme_shapes(rng):
    """x ± s n̂_out(x) has distance ±s: outside for any s, inside for s below the smallest
    radius of curvature a_min²/a_max (Blaschke's rolling theorem). Aspect ratios up to 100."""
    for a in ([0.05, 0.0005, 0.02], [0.001, 0.1, 0.1], [0.02, 0.02, 0.02], [0.07, 0.03, 0.03]):
        a = np.asarray(a)
        obj = gj.ellipsoid(a, position=_POSITION, orientation=_ANGLES)
        u = rng.normal(size=(16, 3))
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        u[0] = [0, 1, 0]
        x = a * u
        n_out = x / a**2
        n_out /= np.linalg.norm(n_out, axis=-1, keepdims=True)
        rho_min = a.min() ** 2 / a.max()
        s = np.concatenate([rng.uniform(0, 3 * a.max(), 8), -rng.uniform(0, 0.99 * rho_min, 8)])
        s[:2] = [1e-9, 0.0]
        p_world = _to_world(obj, x + s[:, None] * n_out)
        np.testing.assert_allclose(np.asarray(sd_jit(obj, p_world)), s, atol=_TOL_SAME, rtol=_RTOL_SD)
        np.testing.assert_allclose(np.asarray(normal_jit(obj, p_world)), -n_out @ _R(obj).T, atol=_TOL_FORMULA)
        np.testing.assert_allclose(np.asarray(closest_jit(obj, p_world)), _to_world(obj, x), atol=_TOL_SAME)


def test_ellipsoid_with_equal_axes_is_a_sphere(rng):
    p = _POSITION + rng.normal(size=(12, 3)) * 0.02
    sd_sphere = np.asarray(sd_jit(OBJECTS["sphere"], p))
    sd_ell = np.asarray(sd_jit(gj.ellipsoid((0.02, 0.02, 0.02), position=_POSITION, orientation=_ANGLES), p))
    np.testing.assert_allclose(sd_ell, sd_sphere, atol=_TOL_SAME)


# --- derivatives ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(OBJECTS))
def test_gradient_matches_finite_differences_and_normal(name, rng):
    obj = OBJECTS[name]
    p = np.asarray(obj.position) + rng.normal(size=(8, 3)) * 0.025  # inside and outside
    grad = np.asarray(sd_grad_jit(obj, p))
    fd = np.zeros_like(p)
    for k in range(3):
        step = np.zeros(3)
        step[k] = _FD_STEP
        fd[:, k] = (np.asarray(sd_jit(obj, p + step)) - np.asarray(sd_jit(obj, p - step))) / (2 * _FD_STEP)
    np.testing.assert_allclose(grad, fd, atol=_FD_TOL)
    np.testing.assert_allclose(grad, -np.asarray(normal_jit(obj, p)), atol=_TOL_ORTHONORMAL)
    np.testing.assert_allclose(np.linalg.norm(grad, axis=-1), 1.0, atol=_TOL_ORTHONORMAL)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_gradient_wrt_object_sizes_and_position(name, rng):
    """Objects are differentiable pytrees: ∂sd/∂(sizes, position) against central differences."""
    obj = OBJECTS[name]
    size_field = {"cylinder": "radius", "sphere": "radius", "box": "half_extents", "ellipsoid": "semi_axes"}[name]
    p = np.asarray(obj.position) + rng.normal(size=3) * 0.025
    grad_obj = sd_grad_obj_jit(obj, p)
    fields = [size_field, "position"] + (["height"] if name == "cylinder" else [])
    for field in fields:
        value = np.asarray(getattr(obj, field), dtype=float)
        analytic = np.asarray(getattr(grad_obj, field)).reshape(-1)
        for k in range(value.size):
            step = np.zeros(value.size)
            step[k] = _FD_STEP
            plus = dataclasses.replace(obj, **{field: jnp.asarray((value.reshape(-1) + step).reshape(value.shape))})
            minus = dataclasses.replace(obj, **{field: jnp.asarray((value.reshape(-1) - step).reshape(value.shape))})
            fd = (float(sd_jit(plus, p)) - float(sd_jit(minus, p))) / (2 * _FD_STEP)
            assert analytic[k] == pytest.approx(fd, abs=_FD_TOL), (field, k)
    # Translating the object by dc moves the distance by -∇_p sd · dc.
    np.testing.assert_allclose(np.asarray(grad_obj.position), -np.asarray(sd_grad_jit(obj, p[None]))[0], atol=_TOL_ORTHONORMAL)


def test_medial_points_are_finite_and_deterministic():
    """Centre of each shape and the cylinder axis: finite unit normal = -∇sd (fallback choices)."""
    for name, obj in OBJECTS.items():
        R = _R(obj)
        p = np.stack([_POSITION, _to_world(obj, [0.0, 0.01, 0.0]), _to_world(obj, [0.0, -0.01, 0.0])])
        n = np.asarray(normal_jit(obj, p))
        g = np.asarray(sd_grad_jit(obj, p))
        hess = np.asarray(sd_hess_jit(obj, p))
        assert np.all(np.isfinite(n)) and np.all(np.isfinite(g)) and np.all(np.isfinite(hess)), name
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=_TOL_UNIT, err_msg=name)
        np.testing.assert_allclose(g, -n, atol=_TOL_UNIT, err_msg=name)
        expected = {"sphere": -R[:, 0], "cylinder": -R[:, 0], "box": -R[:, 0], "ellipsoid": -R[:, 1]}[name]
        np.testing.assert_allclose(n[0], expected, atol=_TOL_UNIT, err_msg=name)


def test_ellipsoid_hessian_matches_finite_differences(rng):
    """Second derivatives (the derivative of the normal) are exact too, near the medial plane."""
    obj = OBJECTS["ellipsoid"]
    p_object = np.concatenate([rng.normal(size=(4, 3)) * 0.02, [[0.01, 1e-4, 0.004]]])
    p = _to_world(obj, p_object)
    hess = np.asarray(sd_hess_jit(obj, p))
    fd = np.zeros_like(hess)
    eps = 1e-6
    for k in range(3):
        step = np.zeros(3)
        step[k] = eps
        fd[..., k] = (np.asarray(sd_grad_jit(obj, p + step)) - np.asarray(sd_grad_jit(obj, p - step))) / (2 * eps)
    np.testing.assert_allclose(hess, fd, atol=_FD_RTOL_HESSIAN * np.abs(fd).max())
    np.testing.assert_allclose(hess, np.swapaxes(hess, -1, -2), atol=_TOL_SYMMETRIC)


# --- poses, batching, pytrees ---------------------------------------------------------------


@pytest.mark.parametrize("name", list(OBJECTS))
def test_posed_object_equals_transformed_query(name, rng):
    posed = OBJECTS[name]
    local = dataclasses.replace(posed, position=jnp.zeros(3), rotation=jnp.eye(3))
    p_world = np.asarray(posed.position) + rng.normal(size=(8, 3)) * 0.03
    p_object = _to_local(posed, p_world)
    np.testing.assert_allclose(np.asarray(sd_jit(posed, p_world)), np.asarray(sd_jit(local, p_object)), atol=_TOL_SAME)
    np.testing.assert_allclose(
        np.asarray(normal_jit(posed, p_world)), np.asarray(normal_jit(local, p_object)) @ _R(posed).T, atol=_TOL_ORTHONORMAL
    )
    if name in PARAMETRIZED:
        coords = _coords_batch(name, rng, n=3)
        p_l, R_l = frame_jit(local, coords)
        p_w, R_w = frame_jit(posed, coords)
        np.testing.assert_allclose(np.asarray(p_w), _to_world(posed, np.asarray(p_l)), atol=_TOL_SAME)
        np.testing.assert_allclose(np.asarray(R_w), _R(posed) @ np.asarray(R_l), atol=_TOL_SAME)


def test_orientation_keyword_and_rotation_agree():
    R = np.asarray(gj.model.kinematics.rotation_xyz_fixed(jnp.asarray(_ANGLES)))
    a = gj.cylinder(0.02, 0.15, orientation=_ANGLES)
    b = gj.cylinder(0.02, 0.15, rotation=R)
    c = gj.cylinder(0.02, 0.15, rotation=R + 1e-8)  # slightly off: accepted, re-orthonormalized
    np.testing.assert_allclose(np.asarray(a.rotation), np.asarray(b.rotation), atol=_TOL_SAME)
    # concrete angles take a NumPy path; traced ones (and float32) the jnp one
    traced = jax.jit(lambda ang: gj.cylinder(0.02, 0.15, orientation=ang).rotation)(jnp.asarray(_ANGLES))
    np.testing.assert_allclose(np.asarray(traced), R, atol=_TOL_SAME)
    a32 = gj.cylinder(0.02, 0.15, orientation=_ANGLES, dtype=jnp.float32).rotation
    assert a32.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(a32), R, atol=_TOL_F32)
    Rc = np.asarray(c.rotation)
    np.testing.assert_allclose(Rc.T @ Rc, np.eye(3), atol=_TOL_SAME)
    np.testing.assert_allclose(Rc, R, atol=_TOL_F32)
    np.testing.assert_array_equal(np.asarray(gj.sphere(0.02).rotation), np.eye(3))
    # The thesis' convention: the cylinder axis is local y (here rotated to world z by α = 90°).
    d = gj.cylinder(0.02, 0.15, orientation=(np.pi / 2, 0.0, 0.0))
    assert float(gj.signed_distance(d, [0.0, 0.0, 0.075])) == pytest.approx(0.0, abs=_TOL_SAME)
    assert float(gj.signed_distance(d, [0.0, 0.075, 0.0])) == pytest.approx(0.075 - 0.02, abs=_TOL_SAME)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_jit_vmap_loop_agree(name, rng):
    obj = OBJECTS[name]
    p = np.asarray(obj.position) + rng.normal(size=(4, 3)) * 0.025
    eager = np.asarray(gj.signed_distance(obj, p))
    jitted = np.asarray(sd_jit(obj, p))
    vmapped = np.asarray(jax.jit(jax.vmap(gj.signed_distance, in_axes=(None, 0)))(obj, p))
    loop = np.array([float(sd_jit(obj, pi)) for pi in p])
    for other in (jitted, vmapped, loop):
        np.testing.assert_allclose(other, eager, atol=_TOL_SAME)
    # Leading batch axes of any rank.
    np.testing.assert_allclose(np.asarray(sd_jit(obj, p.reshape(2, 2, 3))).ravel(), eager, atol=_TOL_SAME)
    if name in PARAMETRIZED:
        coords = _coords_batch(name, rng, n=2)
        p_e, R_e = gj.surface_frame(obj, coords)
        p_j, R_j = frame_jit(obj, coords)
        p_v, R_v = jax.jit(jax.vmap(gj.surface_frame, in_axes=(None, 0)))(obj, coords)
        loop = [frame_jit(obj, c) for c in coords]
        p_l, R_l = np.stack([np.asarray(x[0]) for x in loop]), np.stack([np.asarray(x[1]) for x in loop])
        for p_o, R_o in ((p_j, R_j), (p_v, R_v), (p_l, R_l)):
            np.testing.assert_allclose(np.asarray(p_o), np.asarray(p_e), atol=_TOL_SAME)
            np.testing.assert_allclose(np.asarray(R_o), np.asarray(R_e), atol=_TOL_SAME)


def test_objects_are_pytrees_and_vmap_over_a_batch_of_objects():
    obj = OBJECTS["cylinder"]
    leaves = jax.tree_util.tree_leaves(obj)
    assert len(leaves) == 5 and all(isinstance(x, jax.Array) for x in leaves)
    with pytest.raises(Exception):
        obj.radius = 1.0  # frozen
    radii = jnp.array([0.01, 0.02, 0.03])
    batch = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 3), obj)
    batch = dataclasses.replace(batch, radius=radii)
    p = np.asarray(obj.position)
    sd = jax.vmap(gj.signed_distance, in_axes=(0, None))(batch, p)
    np.testing.assert_allclose(np.asarray(sd), -np.asarray(radii), atol=_TOL_SAME)
    # Constructors accept traced values (shape checks only) -> differentiate through them.
    d_sd_d_radius = jax.jit(jax.grad(lambda r: gj.signed_distance(gj.cylinder(r, 0.15), jnp.array([0.05, 0.0, 0.0]))))(0.02)
    assert float(d_sd_d_radius) == pytest.approx(-1.0)


def test_float32_objects():
    """dtype=float32 objects compute in float32 and stay finite everywhere (centre included)."""
    p64 = np.concatenate([_POSITION[None], _POSITION + np.random.default_rng(3).normal(size=(3, 3)) * 0.02])
    p32 = jnp.asarray(p64, jnp.float32)
    for f32, f64 in (
        (gj.ellipsoid((0.03, 0.012, 0.02), position=_POSITION, orientation=_ANGLES, dtype=jnp.float32), OBJECTS["ellipsoid"]),
        (gj.cylinder(0.02, 0.15, position=_POSITION, orientation=_ANGLES, dtype="float32"), OBJECTS["cylinder"]),
    ):
        assert all(x.dtype == jnp.float32 for x in jax.tree_util.tree_leaves(f32))
        for x in (sd_jit(f32, p32), normal_jit(f32, p32), sd_grad_jit(f32, p32)):
            assert x.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(x)))
        np.testing.assert_allclose(np.asarray(sd_jit(f32, p32)), np.asarray(sd_jit(f64, p64)), atol=_TOL_F32_DIST)


# --- mass properties ------------------------------------------------------------------------


def test_weight_wrench():
    obj = OBJECTS["cylinder"]  # default mass: the thesis' 200 g
    np.testing.assert_allclose(np.asarray(gj.weight_wrench(obj)), [0.0, -0.2 * 9.81, 0.0, 0.0, 0.0, 0.0], atol=_TOL_SAME)
    heavy = gj.sphere(0.02, mass=0.5)
    w = np.asarray(jax.jit(gj.weight_wrench)(heavy, jnp.array([0.0, 0.0, -9.80665])))
    np.testing.assert_allclose(w, [0.0, 0.0, -0.5 * 9.80665, 0.0, 0.0, 0.0], atol=_TOL_SAME)
    dw_dm = jax.jacfwd(lambda m: gj.weight_wrench(gj.box((0.01, 0.01, 0.01), mass=m)))(0.3)
    np.testing.assert_allclose(np.asarray(dw_dm), [0.0, -9.81, 0.0, 0.0, 0.0, 0.0], atol=_TOL_SAME)


def test_volume():
    assert float(gj.model.objects.volume(gj.cylinder(0.02, 0.15))) == pytest.approx(np.pi * 0.02**2 * 0.15, rel=_RTOL_VOLUME)
    assert float(gj.model.objects.volume(gj.sphere(0.02))) == pytest.approx(4 / 3 * np.pi * 0.02**3, rel=_RTOL_VOLUME)
    assert float(gj.model.objects.volume(gj.box((0.01, 0.02, 0.03)))) == pytest.approx(8 * 0.01 * 0.02 * 0.03, rel=_RTOL_VOLUME)
    assert float(gj.model.objects.volume(gj.ellipsoid((0.01, 0.02, 0.03)))) == pytest.approx(4 / 3 * np.pi * 6e-6, rel=_RTOL_VOLUME)


# --- validation -----------------------------------------------------------------------------

_IMPROPER = np.diag([1.0, 1.0, -1.0])
_BAD_INPUTS = [
    (lambda: gj.cylinder(-0.02, 0.15), "radius"),
    (lambda: gj.cylinder(0.02, 0.0), "height"),
    (lambda: gj.cylinder((0.02, 0.03), 0.15), "radius"),
    (lambda: gj.cylinder("wide", 0.15), "radius"),
    (lambda: gj.sphere(np.nan), "radius"),
    (lambda: gj.sphere(0.0), "radius"),
    (lambda: gj.box((0.01, 0.02)), "half_extents"),
    (lambda: gj.box((0.01, -0.02, 0.03)), "half_extents"),
    (lambda: gj.ellipsoid((0.01, 0.02, np.inf)), "semi_axes"),
    (lambda: gj.ellipsoid((0.01, 0.0, 0.03)), "semi_axes"),
    (lambda: gj.sphere(0.02, mass=0.0), "mass"),
    (lambda: gj.sphere(0.02, mass=-1.0), "mass"),
    (lambda: gj.sphere(0.02, mass=(0.1, 0.2)), "mass"),
    (lambda: gj.sphere(0.02, position=(0.0, 0.0)), "position"),
    (lambda: gj.sphere(0.02, position=(0.0, np.nan, 0.0)), "position"),
    (lambda: gj.sphere(0.02, rotation=_IMPROPER), "rotation.*improper"),
    (lambda: gj.sphere(0.02, rotation=2 * np.eye(3)), "rotation.*orthonormal"),
    (lambda: gj.sphere(0.02, rotation=np.eye(2)), "rotation"),
    (lambda: gj.sphere(0.02, orientation=(0.0, 0.0)), "orientation"),
    (lambda: gj.sphere(0.02, orientation=(0.0, np.inf, 0.0)), "orientation"),
    (lambda: gj.sphere(0.02, rotation=np.eye(3), orientation=(0.0, 0.0, 0.0)), "rotation, orientation"),
    (lambda: gj.sphere(0.02, dtype=jnp.int32), "dtype"),
    (lambda: gj.signed_distance(OBJECTS["box"], np.zeros(2)), "p_world"),
    (lambda: gj.model.surfaces.surface_normal(OBJECTS["box"], [0.0, np.nan, 0.0]), "p_world"),
    (lambda: gj.surface_frame(OBJECTS["cylinder"], np.zeros(3)), "coords"),
    (lambda: gj.weight_wrench(OBJECTS["cylinder"], (0.0, -9.81)), "gravity"),
]


@pytest.mark.parametrize("make, field", _BAD_INPUTS)
def test_bad_input_raises_naming_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_wrong_object_type_raises():
    with pytest.raises(TypeError, match="obj"):
        gj.signed_distance("cylinder", np.zeros(3))
