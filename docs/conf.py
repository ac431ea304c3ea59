"""Sphinx configuration of the quatbatch documentation (``make docs``)."""

import sys
from pathlib import Path

import quatbatch

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS))  # for _generate, beside this file

import _generate  # noqa: E402

_generate.write_all()  # API and CLI pages from the code (docs/_generate.py)

project = "quatbatch"
copyright = "quatbatch developers"
release = version = quatbatch.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "matplotlib.sphinxext.plot_directive",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip"]
suppress_warnings = ["myst.header"]  # BENCHMARKS.md, included, starts its sections at level 2
myst_heading_anchors = 3

autosummary_generate = True
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# The gallery: examples/ run at build time, their printed output and figures shown
# (`make docs DOCS_QUICK=1` passes -D plot_gallery=0: the pages without running them).
sphinx_gallery_conf = {
    "examples_dirs": str(DOCS.parent / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r".*\.py$",  # run every example, not just plot_*.py
    "plot_gallery": "True",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "matplotlib_animations": False,
    "min_reported_time": 1,
    "reset_argv": _generate.GalleryArgv(),
}

plot_include_source = True
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 100)]

html_theme = "pydata_sphinx_theme"
html_title = f"quatbatch {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path = []
