"""Former name of :mod:`sklearn_ihgmm._mixture` (kept so that old imports still work).

``validate_params`` is now :func:`sklearn_ihgmm._checks.check_mixture` (the old name
read like scikit-learn's ``_validate_params``); ``check_rigid_pose`` lives in
:mod:`sklearn_ihgmm._checks`. Import from those modules in new code.
"""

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
