"""Independent references for the quality tests: qhull (scipy.spatial.ConvexHull) and plain numpy.

Nothing here imports mrjax: the wrenches are rebuilt from the dissertation's
formulas (3.2), (3.8) in numpy, and epsilon is read off qhull facet offsets as
GraspIt! does.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import ConvexHull, QhullError


#: qhull's facet offsets carry ~1e-16 of rounding noise: a reference epsilon at or below this is the origin on
#: the hull boundary, counted as not force closure
FC_REF_TOL = 1e-12


def np_tangent_basis(n):
    """Frisvad's basis in numpy (same convention as the library; a fact, not code under test)."""
    nx, ny, nz = n
    rho2 = nx * nx + ny * ny
    if nz < 0 and rho2 < np.sqrt(np.finfo(float).tiny):
        return np.array([0.0, -1.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    a = (1.0 - nz) / rho2 if nz < 0 else 1.0 / (1.0 + nz)  # 1 / (1 + nz) without its cancellation near -z
    b = -nx * ny * a
    return np.array([1.0 - nx * nx * a, b, -nx]), np.array([b, 1.0 - ny * ny * a, -ny])


def np_wrenches(points, normals, mu, n_edges, lam):
    """Hard-finger primitive wrenches (3.2), (3.8) for one grasp: (C*n_edges, 6)."""
    out = []
    for p, n, m in zip(points, normals, mu):
        n = n / np.linalg.norm(n)
        o, t = np_tangent_basis(n)
        for k in range(n_edges):
            th = 2 * np.pi * k / n_edges
            f = n + m * (np.cos(th) * o + np.sin(th) * t)
            out.append(np.concatenate([f, np.cross(p, f) / lam]))
    return np.array(out)


def affine_rank(pts, rtol=1e-10):
    pts = np.asarray(pts, float)
    if len(pts) == 0:
        return 0
    x = pts - pts.mean(0)
    s = np.linalg.svd(x, compute_uv=False)
    scale = max(np.abs(pts).max(), 1e-300)
    return int(np.sum(s > rtol * scale * max(1.0, np.sqrt(len(pts)))))


def qhull_epsilon(pts):
    """(epsilon, joggled) from qhull: min over facets of -offset, clipped at 0; flat sets give 0.

    Returns ``joggled=True`` when plain qhull failed and 'QJ' was needed.
    """
    pts = np.asarray(pts, float)
    if len(pts) < 7 or affine_rank(pts) < 6:
        return 0.0, False
    try:
        hull = ConvexHull(pts)
        jog = False
    except QhullError:
        hull = ConvexHull(pts, qhull_options="QJ")
        jog = True
    eps = float(np.min(-hull.equations[:, -1]))
    return max(eps, 0.0), jog


def minkowski_points(groups):
    """Explicit Minkowski sum of point groups (small cases only)."""
    groups = [np.asarray(g) for g in groups if len(g)]
    out = []
    for combo in itertools.product(*[range(len(g)) for g in groups]):
        out.append(sum(g[i] for g, i in zip(groups, combo)))
    return np.array(out)


def random_grasp(rng, n_contacts, *, mu_range=(0.1, 1.5), scale=1.0):
    """Contacts on a random ellipsoid-ish object: points on a sphere, inward normals perturbed."""
    p = rng.normal(size=(n_contacts, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    p *= scale * rng.uniform(0.5, 1.5, size=(n_contacts, 1))
    n = -p / np.linalg.norm(p, axis=1, keepdims=True) + 0.3 * rng.normal(size=(n_contacts, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    mu = rng.uniform(*mu_range, size=n_contacts)
    return p, n, mu
