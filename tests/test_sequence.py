"""compress_frames: the same models as frame-by-frame fits, in order, in parallel."""

import numpy as np
import pytest

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.datasets import make_depth_sequence
from sklearn_ihgmm.sequence import compress_frames, progress


@pytest.fixture(scope="module")
def sequence():
    seq = make_depth_sequence(4, width=320, height=240, seed=3)
    return seq, Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)


@pytest.mark.parametrize("n_jobs, prefer", [(None, "threads"), (2, "threads"), (2, "processes")])
def test_models_equal_frame_by_frame_fits(sequence, n_jobs, prefer):
    seq, camera = sequence
    out = compress_frames(
        seq.depth, camera, n_jobs=n_jobs, prefer=prefer, estimator=IHGaussianMixture(lambda_c=100.0)
    )
    assert [f.index for f in out] == list(range(4))
    for depth, frame in zip(seq.depth, out):
        points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)
        ref = IHGaussianMixture(lambda_c=100.0).fit(points)
        assert frame.n_points == len(points) and frame.seconds > 0
        np.testing.assert_array_equal(frame.model.means_, ref.means_)
        np.testing.assert_array_equal(frame.model.covariances_, ref.covariances_)


def test_preset_names_and_frames_objects(sequence):
    from sklearn_ihgmm.io import DepthFrame

    seq, _ = sequence
    frames = [DepthFrame(0.0, d, None, "x") for d in seq.depth[:2]]
    out = compress_frames(frames, "kinect")
    assert len(out) == 2 and out[0].model.n_components_ >= 1


def test_progress_bar(capsys):
    assert list(progress(range(3), "work", enabled=True)) == [0, 1, 2]
    err = capsys.readouterr().err
    assert "work [" in err and "3/3" in err
    assert list(progress(iter([1, 2]), "quiet", total=2, enabled=False)) == [1, 2]
    assert capsys.readouterr().err == ""


def test_compress_frames_reads_with_a_pixel_stride():
    from sklearn.utils._param_validation import InvalidParameterError

    seq = make_depth_sequence(2, width=160, height=120, seed=1)
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    out = compress_frames(seq.depth, camera, pixel_stride=2)
    for frame, depth in zip(out, seq.depth):
        points = DepthMapTransformer.from_intrinsics(camera, pixel_stride=2).fit_transform(depth)
        assert frame.n_points == len(points)
        np.testing.assert_array_equal(frame.model.means_, IHGaussianMixture().fit(points).means_)
    with pytest.raises(InvalidParameterError, match="pixel_stride"):  # at once, not per frame
        compress_frames(seq.depth, camera, pixel_stride=0)
