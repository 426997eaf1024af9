"""Sphinx configuration of jdr's documentation (``make docs``).

Sphinx with numpydoc docstrings and sphinx-gallery, as scikit-image does (kornia and BlenderProc
use Sphinx too): the API reference is generated from the docstrings, the gallery's scripts run at
build time on tiny renders, and pages are Markdown (MyST) so the guide reads the same on GitHub.
"""

import os
import sys
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jdr  # noqa: E402

project = "jdr"
author = "the jdr developers"
copyright = f"{date.today().year}, {author}"
release = jdr.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py", "auto_examples/*.zip",
                    "auto_examples/*.md5", "auto_examples/*.json", "**/sg_execution_times.rst"]
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
suppress_warnings = ["myst.header"]

autosummary_generate = True
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

# The gallery's scripts call the `jdr` command of this interpreter's environment.
os.environ["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
# The gallery renders its own tiny datasets into this folder (one Blender run, reused by every script).
os.environ.setdefault("JDR_GALLERY_DATA", str(ROOT / "docs" / "_build" / "gallery-data"))
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "show_memory": False,
    "thumbnail_size": (480, 360),  # drawn at up to 320 px wide (_static/jdr.css): sharp, not tiny
}

html_theme = "pydata_sphinx_theme"
html_title = f"jdr {release}"
html_static_path = ["_static"]
html_css_files = ["jdr.css"]  # a wider column, wrapped commands, larger gallery thumbnails
html_theme_options = {
    "navigation_depth": 2,
    "header_links_before_dropdown": 4,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
# Nothing fetched at build or view time: no external fonts, no analytics, no version switcher.
html_theme_options["icon_links"] = []
html_context = {"default_mode": "light"}
