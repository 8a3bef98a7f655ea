"""compress_frames on a Dask cluster: two worker processes, results equal to the serial run."""

import numpy as np
import pytest

from sklearn_ihgmm.sequence import compress_frames

from .conftest import shared_data_dir

DATA = shared_data_dir()


def test_scheduler_of_the_wrong_type_is_refused():
    pytest.importorskip("dask.distributed")
    with pytest.raises(ValueError, match="scheduler must be the address of a Dask scheduler"):
        compress_frames([np.ones((4, 4), np.uint16)], "tum_fr1", scheduler=8786)


@pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared TUM frames not found (set IHGMM_DATA)",
)
def test_local_cluster_of_two_processes_gives_the_serial_models():
    distributed = pytest.importorskip("dask.distributed")
    from sklearn_ihgmm.io import read_depth_png

    paths = sorted((DATA / "tum_fr1_xyz" / "depth").glob("*.png"))
    serial = compress_frames([read_depth_png(p) for p in paths], "tum_fr1", n_jobs=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        # paths: the workers read the images; the address: compress_frames opens a client
        by_address = compress_frames(
            paths, "tum_fr1", scheduler=cluster.scheduler_address, return_as="generator"
        )
        frames = list(by_address)
        with distributed.Client(cluster) as client:
            # a worker that ran a frame has imported the estimator
            ran = client.run(lambda: "sklearn_ihgmm._estimator" in __import__("sys").modules)
    assert list(ran.values()) == [True, True]  # both worker processes took frames
    assert [f.index for f in frames] == list(range(len(paths)))
    for ours, ref in zip(frames, serial):
        assert ours.n_points == ref.n_points
        assert ours.model.to_bytes("float64") == ref.model.to_bytes("float64")
        np.testing.assert_array_equal(ours.model.covariances_, ref.model.covariances_)


def test_cli_compress_on_a_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from sklearn_ihgmm.cli import main
    from sklearn_ihgmm.datasets import make_depth_sequence

    from .conftest import write_tum_folder

    seq = make_depth_sequence(3, width=80, height=60, seed=0)
    (tmp_path / "seq").mkdir()
    camera = write_tum_folder(tmp_path / "seq", seq)
    assert main(["compress", str(tmp_path / "seq"), "-o", str(tmp_path / "here"), *camera]) == 0
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        assert (
            main(
                [
                    "compress",
                    str(tmp_path / "seq"),
                    "-o",
                    str(tmp_path / "there"),
                    "--scheduler",
                    cluster.scheduler_address,
                    *camera,
                ]
            )
            == 0
        )
    here = sorted((tmp_path / "here").iterdir())
    assert len(here) == 3
    for a in here:
        assert a.read_bytes() == (tmp_path / "there" / a.name).read_bytes()
