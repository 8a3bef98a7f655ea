"""scikit-learn's estimator checks, with no expected failures."""

from sklearn.utils.estimator_checks import parametrize_with_checks

from sklearn_ihgmm import IHGaussianMixture


@parametrize_with_checks(
    [
        IHGaussianMixture(),
        IHGaussianMixture("aic"),
        IHGaussianMixture("bic"),
        IHGaussianMixture(segment_distance=None, init="k-means++"),
    ]
)
def test_sklearn_compatible_estimator(estimator, check):
    check(estimator)
