"""
Writing your own split criterion
================================

A criterion scores the two candidates of every node -- the node kept whole and the
node split in two -- and the split is kept when it scores higher. This one keeps a
split while it buys enough coverage of the voxel grid per component.
"""

from sklearn_ihgmm import Criterion, IHGaussianMixture
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.metrics import reconstruction_accuracy


class CoveragePerComponent(Criterion):
    """Coverage of the node's cells, minus a price per component."""

    def __init__(self, price=0.02):
        self.price = price

    def score(self, candidate):
        return (
            candidate.coverage_rate
            + 0.5 * candidate.reconstruction_accuracy
            - self.price * candidate.n_components
        )


seq = make_depth_sequence(1, seed=0)
points = DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy).fit_transform(seq.depth[0])
for criterion in ["E", "bic", CoveragePerComponent(0.02), CoveragePerComponent(0.005)]:
    gmm = IHGaussianMixture(criterion).fit(points)
    print(
        f"{criterion!s:<40} components {gmm.n_components_:>4}  "
        f"R {reconstruction_accuracy(points, gmm):.3f}"
    )
