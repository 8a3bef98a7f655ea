"""
The evaluation index E against AIC and BIC
==========================================

The criterion decides, at every node of the hierarchy, whether a split is kept. The
paper's evaluation index ``E = lambda_h H - lambda_c C + lambda_r R`` weighs the
likelihood against the number of components and the reconstruction accuracy R; AIC
and BIC weigh the likelihood against the number of parameters only. This example fits
each criterion to a few frames of the built-in synthetic room and compares what they
cost (components, bytes) and what they buy (R).
"""

import matplotlib.pyplot as plt
import numpy as np

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.metrics import compression_rate, reconstruction_accuracy

seq = make_depth_sequence(6, seed=1)
pre = DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
clouds = [pre.fit_transform(d) for d in seq.depth]

criteria = ["E", "aic", "bic"]
results = {c: {"components": [], "R": [], "bytes %": []} for c in criteria}
for X in clouds:
    for c in criteria:
        gmm = IHGaussianMixture(c).fit(X)
        results[c]["components"].append(gmm.n_components_)
        results[c]["R"].append(reconstruction_accuracy(X, gmm))
        results[c]["bytes %"].append(100 * compression_rate(X, gmm))

print(f"{len(clouds)} frames, {np.mean([len(X) for X in clouds]):.0f} filtered points each")
print(f"{'criterion':<10} {'components':>10} {'R':>6} {'bytes %':>8}")
for c in criteria:
    r = results[c]
    print(
        f"{c:<10} {np.mean(r['components']):>10.1f} {np.mean(r['R']):>6.3f} "
        f"{np.mean(r['bytes %']):>8.1f}"
    )

# %%
# Frame by frame. AIC charges 2 per parameter, BIC ``log n`` (about 7 for a node of a
# thousand points), so BIC stops splitting earlier and its mixtures are the smallest
# and the least accurate. E charges ``lambda_c / n`` per component and adds
# ``lambda_r R``, a reward for covering the occupied voxels that neither information
# criterion sees.
frames = np.arange(len(clouds))
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), constrained_layout=True)
for ax, key in zip(axes, ["components", "R", "bytes %"]):
    for c, marker in zip(criteria, "osD"):
        ax.plot(frames, results[c][key], marker=marker, label=c)
    ax.set_xlabel("frame")
    ax.set_title(key if key != "bytes %" else "mixture bytes, % of the points'")
    ax.set_xticks(frames)
axes[0].legend()
