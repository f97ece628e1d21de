"""Sphinx configuration of the documentation site (``make docs``)."""

from __future__ import annotations

import os
from importlib import metadata

project = "prcontact"
author = "the prcontact developers"
release = version = metadata.version("prcontact")

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "tutorials", "auto_tutorials/*.ipynb", "auto_tutorials/*.py.md5"]

autosummary_generate = True
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc's Parameters sections say it, once
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
myst_heading_anchors = 3

# the tutorials run when the site is built (and in make test: tests/test_tutorials.py);
# PRCONTACT_DOCS_NO_RUN=1 builds the pages without running them
sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/tutorial_",
    "plot_gallery": "False" if os.environ.get("PRCONTACT_DOCS_NO_RUN") == "1" else "True",
    "download_all_examples": False,
    "remove_config_comments": True,
}

html_theme = "pydata_sphinx_theme"
html_title = "prcontact"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
