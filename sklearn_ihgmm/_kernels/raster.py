"""A z-buffer rasteriser of triangle meshes: the kernel of ``datasets.render_depth_image``.

Triangles in camera coordinates (x right, y down, z forward) are projected with a
pinhole camera, clipped against the plane ``z = near`` (Sutherland-Hodgman) and
drawn with perspective-correct depth (``1/z`` is affine in the image).
"""

import numpy as np

from ._jit import njit


@njit
def raster_triangle(p, face, fx, fy, cx, cy, zbuf, fbuf):
    """Z-buffer one triangle ``p`` (3, 3) in camera coordinates, all z >= near."""
    height, width = zbuf.shape
    u0 = fx * p[0, 0] / p[0, 2] + cx
    v0 = fy * p[0, 1] / p[0, 2] + cy
    u1 = fx * p[1, 0] / p[1, 2] + cx
    v1 = fy * p[1, 1] / p[1, 2] + cy
    u2 = fx * p[2, 0] / p[2, 2] + cx
    v2 = fy * p[2, 1] / p[2, 2] + cy
    umin = max(0.0, np.ceil(min(u0, min(u1, u2))))
    umax = min(width - 1.0, np.floor(max(u0, max(u1, u2))))
    vmin = max(0.0, np.ceil(min(v0, min(v1, v2))))
    vmax = min(height - 1.0, np.floor(max(v0, max(v1, v2))))
    if umin > umax or vmin > vmax:
        return
    area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
    if abs(area) < 1e-12:
        return
    inv_area = 1.0 / area
    iz0 = 1.0 / p[0, 2]
    iz1 = 1.0 / p[1, 2]
    iz2 = 1.0 / p[2, 2]
    for v in range(int(vmin), int(vmax) + 1):
        for u in range(int(umin), int(umax) + 1):
            # barycentric coordinates in the image (1/z is affine there)
            w0 = ((u1 - u) * (v2 - v) - (v1 - v) * (u2 - u)) * inv_area
            if w0 < 0.0:
                continue
            w1 = ((u2 - u) * (v0 - v) - (v2 - v) * (u0 - u)) * inv_area
            if w1 < 0.0:
                continue
            w2 = ((u0 - u) * (v1 - v) - (v0 - v) * (u1 - u)) * inv_area
            if w2 < 0.0:
                continue
            iz = (w0 * iz0 + w1 * iz1 + w2 * iz2) / (w0 + w1 + w2)
            if iz <= 0.0:
                continue
            z = 1.0 / iz
            if z < zbuf[v, u]:
                zbuf[v, u] = z
                fbuf[v, u] = face


@njit
def raster_mesh(tris, fx, fy, cx, cy, near, zbuf, fbuf):
    """Rasterise all triangles ``tris`` (T, 3, 3, camera frame) with near clipping."""
    poly = np.empty((4, 3))
    sub = np.empty((3, 3))
    for f in range(tris.shape[0]):
        tri = tris[f]
        n_in = 0
        for i in range(3):
            if tri[i, 2] >= near:
                n_in += 1
        if n_in == 0:
            continue
        if n_in == 3:
            raster_triangle(tri, f, fx, fy, cx, cy, zbuf, fbuf)
            continue
        # Sutherland-Hodgman against the plane z = near (3 or 4 vertices out)
        n = 0
        for i in range(3):
            a = tri[i]
            b = tri[(i + 1) % 3]
            a_in = a[2] >= near
            b_in = b[2] >= near
            if a_in:
                for k in range(3):  # loops, not row assignments: no shape check to compile
                    poly[n, k] = a[k]
                n += 1
            if a_in != b_in:
                s = (near - a[2]) / (b[2] - a[2])
                for k in range(3):
                    poly[n, k] = a[k] + s * (b[k] - a[k])
                poly[n, 2] = near
                n += 1
        for j in range(1, n - 1):
            for k in range(3):
                sub[0, k] = poly[0, k]
                sub[1, k] = poly[j, k]
                sub[2, k] = poly[j + 1, k]
            raster_triangle(sub, f, fx, fy, cx, cy, zbuf, fbuf)
