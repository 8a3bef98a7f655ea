"""Every example script runs to the end, and the figures it prints are right.

Each example has a check below that parses its printed table and tests what the
example claims (orderings, ranges) and the figures that follow from others by
arithmetic (wire sizes ``16 + 40 K``, mesh sizes, byte shares), so that a gallery
page cannot quietly print wrong numbers. A new example needs a check here.
"""

import re
import runpy
from pathlib import Path

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
NUMBER = r"[-+]?\d+(?:\.\d+)?"


def wire_bytes(k):
    """Size of a 3-D float32 model on the wire: 16-byte header, 40 bytes a component."""
    return 16 + 40 * k


def rows(out, pattern):
    """Every match of ``pattern`` (a regex with groups) in ``out``, as tuples."""
    found = re.findall(pattern, out, flags=re.MULTILINE)
    assert found, f"no line matches {pattern!r} in:\n{out}"
    return found


def check_quickstart(out):
    valid = int(rows(out, r"^valid pixels\s+(\d+)$")[0])
    points = int(rows(out, r"^filtered points\s+(\d+)$")[0])
    k, segments = map(int, rows(out, r"^components\s+(\d+) in (\d+) segments$")[0])
    r = float(rows(out, rf"^R\s+({NUMBER})$")[0])
    coverage = float(rows(out, rf"^coverage\s+({NUMBER})$")[0])
    share = float(rows(out, rf"^bytes\s+({NUMBER}) % of the points'$")[0])
    assert valid == 640 * 480  # the synthetic room is closed: every pixel is valid
    assert valid > points > k >= segments >= 1
    assert 0.9 < r <= 1 and 0.9 < coverage <= 1
    # 40 bytes a component against 12 (three float32) a point
    assert share == pytest.approx(100 * 40 * k / (12 * points), abs=0.05)


def check_render_depth(out):
    k, nbytes, image = map(
        int,
        rows(
            out,
            r"^(\d+) components, (\d+) bytes \(the uint16 "
            r"image: (\d+) bytes\)$",
        )[0],
    )
    assert nbytes == wire_bytes(k) and image == 640 * 480 * 2
    mae, median, within = map(
        float,
        rows(
            out,
            rf"^mean absolute error ({NUMBER}) m, "
            rf"median ({NUMBER}) m, (\d+)% of the "
            r"pixels within 5 cm$",
        )[0],
    )
    assert 0 < median < mae < 0.2 and 50 < within <= 100
    sweep = [
        (float(s), float(m), float(e))
        for s, m, e in rows(
            out,
            rf"^n_sigma ({NUMBER}): MAE ({NUMBER}) m, ({NUMBER})% of the valid pixels "
            r"left empty$",
        )
    ]
    assert [s for s, _, _ in sweep] == sorted((s for s, _, _ in sweep), reverse=True)
    empty = [e for _, _, e in sweep]
    assert empty == sorted(empty)  # smaller ellipsoids leave more pixels empty
    assert sweep[0][1] == pytest.approx(mae, abs=1e-3)  # the default is n_sigma 3


def check_hierarchy_levels(out):
    levels = [
        (float(lc), int(k), int(depth), float(r))
        for lc, k, depth, r in rows(
            out,
            rf"^lambda_c\s+({NUMBER}):\s+(\d+) components, deepest leaf at depth (\d+), "
            rf"R ({NUMBER})$",
        )
    ]
    assert [lc for lc, *_ in levels] == sorted((lc for lc, *_ in levels), reverse=True)
    ks = [k for _, k, _, _ in levels]
    assert ks == sorted(ks) and ks[0] == 1 and levels[0][2] == 0  # one leaf: the root
    assert [r for *_, r in levels] == sorted(r for *_, r in levels)
    for _, k, depth, _ in levels:
        assert depth < k  # a full binary tree of depth d has more than d leaves
    nested = rows(out, r"^lambda_c \S+ is a pruned copy of lambda_c \S+: (\w+)$")
    assert nested == ["True"] * (len(levels) - 1)


def check_fusion(out):
    table = {
        name.strip(): (int(k), int(b), float(r), float(ll))
        for name, k, b, r, ll in rows(
            out,
            rf"^(GaussianMixtureMap\(merge='\w+'\)|one IHGaussianMixture on all points)"
            rf"\s+(\d+)\s+(\d+)\s+({NUMBER})\s+({NUMBER})$",
        )
    }
    assert len(table) == 3
    for k, nbytes, r, _ in table.values():
        assert nbytes == wire_bytes(k) and 0.8 < r <= 1
    criterion = table["GaussianMixtureMap(merge='criterion')"]
    nearest = table["GaussianMixtureMap(merge='nearest')"]
    refit = table["one IHGaussianMixture on all points"]
    assert refit[2] > criterion[2] > nearest[2]  # R: the refit, then the criterion's map
    assert criterion[0] < nearest[0]  # with fewer components


def check_export_trimesh(out):
    k, vertices, faces = map(
        int,
        rows(
            out,
            r"^(\d+) ellipsoids: (\d+) vertices, (\d+) "
            r"faces$",
        )[0],
    )
    assert (vertices, faces) == (162 * k, 320 * k)  # one twice-subdivided icosphere each
    for _, size, back in rows(
        out,
        r"^(ellipsoids\.\w+)\s+(\d+) bytes, (\d+) faces read "
        r"back$",
    ):
        assert int(back) == faces and int(size) > 0
    assert int(rows(out, r"^the mixture itself: (\d+) bytes$")[0]) == wire_bytes(k)
    extent = [float(v) for v in rows(out, r"^extent of the points: \[(.*)\] m$")[0].split()]
    assert len(extent) == 3 and all(0 < v < 10 for v in extent)


def _grid(out, n_values):
    head = rf"^\s+({NUMBER})\s+({NUMBER})" + rf"\s+({NUMBER})" * n_values + r"\s+(\d+)$"
    return [tuple(map(float, row)) for row in rows(out, head)]


def _best(out):
    lc, lr = rows(
        out,
        rf"^best: {{'ihgaussianmixture__lambda_c': ({NUMBER}), "
        rf"'ihgaussianmixture__lambda_r': ({NUMBER})}}",
    )[0]
    return float(lc), float(lr)


def check_frame_grid_search(out):
    grid = _grid(out, 3)  # lambda_c, lambda_r, mean R, bytes %, comps, rank
    assert len(grid) == 9 and sorted(g[-1] for g in grid) == list(range(1, 10))
    first = next(g for g in grid if g[-1] == 1)
    assert _best(out) == first[:2]
    score = float(rows(out, rf"^best: .* R = ({NUMBER})$")[0])
    within = [g for g in grid if g[3] <= 20.0]  # the example's byte budget: 20 %
    assert within and score == first[2] == max(g[2] for g in within)
    over = [g[-1] for g in grid if g[3] > 20.0]  # over budget: ranked after the rest
    assert all(rank > len(within) for rank in over)
    by_k = sorted(grid, key=lambda g: g[4])  # the byte share grows with the components
    assert [g[3] for g in by_k] == sorted(g[3] for g in by_k)


def check_gridsearch_lambdas(out):
    grid = _grid(out, 3)  # lambda_c, lambda_r, train R, held-out R, log-lik, rank
    assert len(grid) == 9 and min(g[-1] for g in grid) == 1
    assert all(0 <= g[3] <= g[2] <= 1 for g in grid)  # held out below training, in [0, 1]
    assert _best(out) == next(g for g in grid if g[-1] == 1)[:2]
    assert int(rows(out, r"-> (\d+) components on all points$")[0]) > 1


def check_criteria_comparison(out):
    table = {
        c: (float(k), float(r), float(b))
        for c, k, r, b in rows(out, rf"^(E|aic|bic)\s+({NUMBER})\s+({NUMBER})\s+({NUMBER})$")
    }
    assert set(table) == {"E", "aic", "bic"}
    assert table["bic"][0] < table["aic"][0]  # BIC's penalty is the larger for n > 7
    points = float(rows(out, r"frames, (\d+) filtered points each$")[0])
    for k, r, share in table.values():
        assert 0 < r <= 1
        assert share == pytest.approx(100 * 40 * k / (12 * points), rel=0.15)  # means of ratios


def check_custom_criterion(out):
    table = {
        name.strip(): (int(k), float(r))
        for name, k, r in rows(out, rf"^(.+?)\s+components\s+(\d+)\s+R ({NUMBER})$")
    }
    assert {"E", "bic"} <= set(table)
    assert all(0 <= r <= 1 for _, r in table.values())
    pricey = table["CoveragePerComponent(price=0.02)"]
    cheap = table["CoveragePerComponent(price=0.005)"]
    assert pricey[0] < cheap[0] and pricey[1] < cheap[1]  # a higher price buys fewer


def check_occupancy_planner(out):
    n_surface, n_free = map(int, rows(out, r"^(\d+) surface and (\d+) free-space components$")[0])
    assert n_surface > 0 and n_free > 0
    n_cells, length = rows(out, rf"^path of (\d+) cells, ({NUMBER}) m$")[0]
    assert int(n_cells) >= 2 and float(length) >= 0.1 * (int(n_cells) - 1)  # 10 cm cells
    pattern = rf"^(\d+) samples along the path, largest occupancy ({NUMBER})$"
    n_samples, largest = rows(out, pattern)[0]
    assert int(n_samples) >= 100 * float(length) and float(largest) < 0.2  # every 1 cm, free


def pose_differences(out):
    """The examples that write a data set's folder and read it back: poses as written
    (to the 9 decimals the example writes)."""
    found = {
        name: float(e)
        for name, e in rows(out, rf"^([\w -]+?): largest pose difference ({NUMBER}e-\d+)")
    }
    assert all(e < 1e-8 for e in found.values()), found
    return found


def check_read_tum_icl_nuim(out):
    assert set(pose_differences(out)) == {"TUM RGB-D", "ICL-NUIM"}
    assert "TUM RGB-D folder, 4 frames; frames from depth/*.png, poses from groundtruth.txt" in out
    assert "ICL-NUIM folder, 4 frames; poses from pose.txt (mirrored in y" in out
    assert rows(out, r"^(TUM RGB-D|ICL-NUIM): .* depth scale (\d+)$") == [
        ("TUM RGB-D", "5000"),
        ("ICL-NUIM", "5000"),
    ]
    k = int(rows(out, r"^4 frames -> a map of (\d+) components$")[0])
    assert 4 <= k < 200


def check_read_7scenes_scannet(out):
    assert set(pose_differences(out)) == {"7-Scenes", "ScanNet"}
    assert "poses from frame-*.pose.txt, camera from camera-intrinsics.txt" in out
    assert "camera from intrinsic/intrinsic_depth.txt" in out
    assert rows(out, r"^7-Scenes: .*, (\d+) valid pixels in the strips$") == ["0"]  # 65535 -> 0
    for n, k in rows(out, r"^frame \d: (\d+) points -> (\d+) components$"):
        assert 1 <= int(k) < int(n)


def check_read_open3d_replica(out):
    assert set(pose_differences(out)) == {"Open3D", "Replica"}
    assert "poses from trajectory.log, camera from camera_primesense.json" in out
    assert "camera Intrinsics(fx=131.25, fy=131.25, cx=79.5, cy=59.5, depth_scale=1000.0)" in out
    assert "Replica folder, 3 frames; poses from traj.txt, camera from ../cam_params.json" in out
    metres = float(rows(out, rf"farthest pixel ({NUMBER}) m$")[0])
    assert 1 < metres < 10  # the synthetic room, in Replica's 1/6553.5 m units


def check_viewer(out):
    n_frames = int(rows(out, r"^frames (\d+) of (?:TUM fr1/xyz|the synthetic room)$")[0])
    k = int(rows(out, r"^map (\d+) components$")[0])
    size = int(rows(out, r"^page (\d+) bytes$")[0])
    assert n_frames == 5 and k >= n_frames
    # the viewer's script (about 0.8 MB) and at least 32 bytes a splat
    assert size > 500_000 + 32 * k


def check_building(out):
    frames, components = map(int, rows(out, r"^(\d+) frames, (\d+) components in the map$")[0])
    assert frames > 100 and 10 * frames < components < 100 * frames  # frames merge into it
    pattern = rf"^view \d+: ({NUMBER}) % of the pixels drawn, median \|error\| ({NUMBER}) cm"
    drawn, error = map(float, rows(out, pattern)[0])
    assert drawn > 90 and error < 5


CHECKS = {
    "plot_read_tum_icl_nuim.py": check_read_tum_icl_nuim,
    "plot_read_7scenes_scannet.py": check_read_7scenes_scannet,
    "plot_read_open3d_replica.py": check_read_open3d_replica,
    "plot_building.py": check_building,
    "plot_quickstart.py": check_quickstart,
    "plot_render_depth.py": check_render_depth,
    "plot_hierarchy_levels.py": check_hierarchy_levels,
    "plot_fusion.py": check_fusion,
    "plot_export_trimesh.py": check_export_trimesh,
    "plot_frame_grid_search.py": check_frame_grid_search,
    "plot_gridsearch_lambdas.py": check_gridsearch_lambdas,
    "plot_criteria_comparison.py": check_criteria_comparison,
    "plot_custom_criterion.py": check_custom_criterion,
    "plot_occupancy_planner.py": check_occupancy_planner,
    "plot_viewer.py": check_viewer,
}

#: Examples of an optional extra: they skip where it is not installed.
NEEDS = {"plot_viewer.py": "viser"}


def test_every_example_has_a_check():
    assert sorted(CHECKS) == [p.name for p in EXAMPLES]


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_and_prints_its_figures(script, capsys):
    import matplotlib.pyplot as plt

    if script.name in NEEDS:
        pytest.importorskip(NEEDS[script.name])
    runpy.run_path(str(script), run_name="__main__")
    plt.close("all")
    CHECKS[script.name](capsys.readouterr().out)
