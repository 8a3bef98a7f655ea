"""Former name of :mod:`sklearn_ihgmm._mixture`, deprecated: importing it warns.

Kept so that old imports still work, as the changelog promised when it was renamed;
it will be removed in a future release.

``validate_params`` is now :func:`sklearn_ihgmm._checks.check_mixture` (the old name
read like scikit-learn's ``_validate_params``); ``check_rigid_pose`` lives in
:mod:`sklearn_ihgmm._checks`. Import from those modules in new code.
"""

import warnings

from ._checks import ROTATION_TOL, SYMMETRY_RTOL, WEIGHT_SUM_TOL, check_rigid_pose
from ._checks import check_mixture as validate_params
from ._mixture import fitted_from_params, to_camera_frame, transform_params

__all__ = [
    "validate_params",
    "fitted_from_params",
    "transform_params",
    "check_rigid_pose",
    "to_camera_frame",
    "ROTATION_TOL",
    "SYMMETRY_RTOL",
    "WEIGHT_SUM_TOL",
]

warnings.warn(
    "sklearn_ihgmm._params is deprecated: import fitted_from_params, transform_params and "
    "to_camera_frame from sklearn_ihgmm._mixture, and check_mixture (formerly "
    "validate_params) and check_rigid_pose from sklearn_ihgmm._checks.",
    DeprecationWarning,
    stacklevel=2,
)
