"""Sphinx configuration of the sklearn-ihgmm documentation.

Build (from the repository root; the examples run during the build)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import os
import sys
from pathlib import Path

import sklearn_ihgmm

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

os.environ.setdefault("MPLBACKEND", "Agg")

# -- Project ---------------------------------------------------------------------
project = "sklearn-ihgmm"
author = "sklearn-ihgmm developers"
copyright = "sklearn-ihgmm developers"
release = sklearn_ihgmm.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "perf_table",  # docs/_ext/perf_table.py: the tables of docs/performance.rst
    "registration_table",  # docs/_ext/registration_table.py: docs/registration.rst
    "exchange_tables",  # docs/_ext/exchange_tables.py: the tables of docs/exchange.rst
    "fusion_table",  # docs/_ext/fusion_table.py: the tables of the fusion section
    "bytes_table",  # docs/_ext/bytes_table.py: the tables of docs/bytes.rst
]
# Links to the Python, NumPy, SciPy, scikit-learn, matplotlib and trimesh docs need
# their inventories from the internet; build with IHGMM_DOCS_INTERSPHINX=1 to use them.
# Without them those names are set as plain code (see nitpick_ignore_regex below).
if os.environ.get("IHGMM_DOCS_INTERSPHINX") == "1":
    extensions.append("sphinx.ext.intersphinx")
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "scipy": ("https://docs.scipy.org/doc/scipy", None),
        "sklearn": ("https://scikit-learn.org/stable", None),
        "matplotlib": ("https://matplotlib.org/stable", None),
        "trimesh": ("https://trimesh.org", None),
    }

templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "_scripts",
    "_ext",
    "_templates",
    "README.md",
    "auto_examples/*.ipynb",
    "auto_examples/*.py",
    "auto_examples/*.zip",
    "auto_examples/*.json",
    "auto_examples/*.md5",
]
root_doc = "index"
default_role = "literal"  # `x` in the prose is code, as in the README
nitpicky = True  # every cross-reference must resolve

# References to things outside this package are plain code when intersphinx is off.
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|scipy|sklearn|matplotlib|trimesh|joblib|numba|PIL)\..*"),
]
if "sphinx.ext.intersphinx" in extensions:
    nitpick_ignore_regex = []

# -- autodoc / autosummary / numpydoc -------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autosummary_ignore_module_all = False  # module pages list the names in __all__
TOP_LEVEL = [n for n in sklearn_ihgmm.__all__ if not n.startswith("_")]
autosummary_context = {"top_level": TOP_LEVEL}
autodoc_typehints = "none"  # the numpydoc sections give the types
autodoc_member_order = "bysource"
autoclass_content = "class"
add_module_names = False
numpydoc_show_class_members = False  # the class template lists the members itself
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False

# -- sphinx-gallery --------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(DOCS.parent / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "gallery_order.ExampleOrder",
    "doc_module": ("sklearn_ihgmm",),
    "backreferences_dir": "generated/backreferences",
    "reference_url": {"sklearn_ihgmm": None},
    "remove_config_comments": True,
    "download_all_examples": False,
    "show_memory": False,
    "show_signature": False,
    "min_reported_time": 1,
    "matplotlib_animations": False,
    "default_thumb_file": None,
    "plot_gallery": "True",
    "abort_on_example_error": False,  # report every failing example, then fail
    "write_computation_times": False,  # its page loads scripts from CDNs
}

# -- HTML ------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"sklearn-ihgmm {release}"
html_static_path = []
html_show_sourcelink = False
html_theme_options = {
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_context = {"default_mode": "light"}


# -- Aliases: the top-level names are documented once, at sklearn_ihgmm.<name> -----
def _alias_target(target):
    """``sklearn_ihgmm.depth.DepthMapTransformer.fit`` -> ``sklearn_ihgmm.DepthMapTransformer.fit``.

    Only for names that ``sklearn_ihgmm`` re-exports (the same object), else None.
    """
    parts = target.split(".")
    if len(parts) < 3 or parts[0] != "sklearn_ihgmm":
        return None
    for i in range(2, len(parts)):
        name = parts[i]
        if name in TOP_LEVEL:
            module = ".".join(parts[:i])
            obj = getattr(sys.modules.get(module), name, None)
            if obj is not None and obj is getattr(sklearn_ihgmm, name):
                return ".".join(["sklearn_ihgmm", name] + parts[i + 1 :])
    return None


def _candidates(node):
    """Targets to try for an unresolved reference inside this package's docs."""
    target = node.get("reftarget", "")
    alias = _alias_target(target)
    if alias:
        yield alias
    if "." in target:
        return
    module, cls = node.get("py:module"), node.get("py:class")
    if module and module.startswith("sklearn_ihgmm"):
        # a bare name in a module docstring: the module's name may be a top-level one
        alias = _alias_target(f"{module}.{target}")
        if alias:
            yield alias
        # a bare name in the docstring of a top-level class: look in the module that
        # defines it (e.g. PRESETS next to Intrinsics, in sklearn_ihgmm.camera)
        owner = getattr(sklearn_ihgmm, (cls or "").split(".")[0], None)
        home = getattr(owner, "__module__", "") or ""
        if home.startswith("sklearn_ihgmm.") and "._" not in home:
            yield f"{home}.{target}"


def _resolve_alias(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    for target in _candidates(node):
        found = domain.resolve_xref(
            env, node.get("refdoc"), app.builder, node.get("reftype"), target, node, contnode
        )
        if found is not None:
            return found
    return None


def setup(app):
    app.connect("missing-reference", _resolve_alias)
