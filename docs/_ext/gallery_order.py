"""Order of the examples in the gallery: from the first steps to the specialised."""

ORDER = [
    "plot_quickstart.py",
    "plot_hierarchy_levels.py",
    "plot_criteria_comparison.py",
    "plot_custom_criterion.py",
    "plot_gridsearch_lambdas.py",
    "plot_frame_grid_search.py",
    "plot_fusion.py",
    "plot_read_tum_icl_nuim.py",
    "plot_read_7scenes_scannet.py",
    "plot_read_open3d_replica.py",
    "plot_viewer.py",
    "plot_building.py",
    "plot_render_depth.py",
    "plot_occupancy_planner.py",
    "plot_export_trimesh.py",
]


class ExampleOrder:
    """sphinx-gallery ``within_subsection_order`` key: ORDER first, the rest by name."""

    def __init__(self, src_dir):
        self.src_dir = src_dir

    def __call__(self, filename):
        if filename in ORDER:
            return (0, ORDER.index(filename), filename)
        return (1, 0, filename)

    def __repr__(self):  # sphinx-gallery puts it in the environment's config hash
        return "ExampleOrder"
