"""
Rendering a mixture back to a depth image
=========================================

The robot that receives a mixture can turn it back into the depth image a camera
would see: :func:`~sklearn_ihgmm.render_depth` takes, along each pixel's ray, the most
likely depth of the mixture (among the components whose 3-sigma ellipsoid the ray
meets). :func:`sklearn_ihgmm.plotting.plot_depth_comparison` draws the original, the
render and their difference.
"""

import numpy as np

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, Intrinsics, render_depth
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.plotting import plot_depth_comparison

seq = make_depth_sequence(1, seed=0)
camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
depth = seq.depth[0]
points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)
gmm = IHGaussianMixture().fit(points)
blob = gmm.to_bytes()  # what travels: 16 + 40 bytes per component
received = IHGaussianMixture.from_bytes(blob)
print(f"{gmm.n_components_} components, {len(blob)} bytes (the uint16 image: {depth.nbytes} bytes)")

rendered = render_depth(received, intrinsics=camera, width=depth.shape[1], height=depth.shape[0])
both = (depth > 0) & (rendered > 0)
error = rendered[both] - depth[both] / seq.depth_scale
print(
    f"mean absolute error {np.abs(error).mean():.3f} m, "
    f"median {np.median(np.abs(error)):.3f} m, "
    f"{np.mean(np.abs(error) < 0.05):.0%} of the pixels within 5 cm"
)

# %%
# Large errors sit at depth edges, where the ellipsoids of a near and a far surface
# overlap in the image; flat surfaces come back within a few centimetres.
fig = plot_depth_comparison(depth, rendered, depth_scale=seq.depth_scale)

# %%
# ``n_sigma`` sets how far each ellipsoid reaches: smaller values leave more pixels
# empty (0, "no measurement") and trim the overhang at edges.
for n_sigma in (3.0, 2.0, 1.5):
    r = render_depth(received, intrinsics=camera, n_sigma=n_sigma)
    ok = (depth > 0) & (r > 0)
    mae = np.abs(r[ok] - depth[ok] / seq.depth_scale).mean()
    print(
        f"n_sigma {n_sigma}: MAE {mae:.3f} m, "
        f"{np.mean(r[depth > 0] == 0):.1%} of the valid pixels left empty"
    )
