"""Same input and random_state: bit-identical models across runs and processes."""

import subprocess
import sys

SCRIPT = """
import hashlib, numpy as np
from sklearn_ihgmm import IHGaussianMixture, DepthMapTransformer
from sklearn_ihgmm.datasets import make_depth_sequence
seq = make_depth_sequence(1, width=320, height=240, seed=5)
X = DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy).fit_transform(seq.depth[0])
{unrelated}
h = hashlib.sha256()
for crit in ("E", "aic", "bic"):
    g = IHGaussianMixture(crit, init="k-means++", random_state=3).fit(X)
    for a in (g.weights_, g.means_, g.covariances_, g.precisions_cholesky_):
        h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest())
"""


def digest(unrelated=""):
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(unrelated=unrelated)],
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip()


def test_fits_are_bit_identical_across_processes_and_call_orders():
    first = digest()
    # unrelated work first (other fits, other seeds, global numpy RNG use) changes nothing
    noisy = digest(
        "IHGaussianMixture(init='k-means++').fit(X[::2]); np.random.seed(1); np.random.rand(10)"
    )
    assert len(first) == 64
    assert first == noisy == digest()
