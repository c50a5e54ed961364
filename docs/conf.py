"""Sphinx configuration of GridHVAC's docs site: the Markdown pages of docs/ through MyST-Parser.

Build (extra ``docs``): ``sphinx-build -W --keep-going -b html docs docs/_build/html``; the
quick tests build it the same way (tests/test_docs_site.py). Every ``docs/*.md`` page joins the
site through the glob toctree of ``index.md``.

Links to repository files outside docs/ (``../README.md``, ``../leaderboard/README.md``,
``../examples/tutorial.py``, a folder such as ``../agents/dpc/weights/``) are not pages of the
site; :class:`RepositoryLinks` turns each into a plain link to that file in the checkout the
site was built from (a path relative to the built page), so they work on GitHub (as written)
and in the built site, and a link to a file that does not exist still fails the build.
"""

from __future__ import annotations

import os
from pathlib import Path

from docutils import nodes
from sphinx import addnodes
from sphinx.transforms.post_transforms import SphinxPostTransform

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent

project = "GridHVAC"
author = "GridHVAC developers"
copyright = "GridHVAC developers, BSD-3-Clause"
extensions = ["myst_parser"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3                 # GitHub-style #anchors for headings down to ###
html_theme = "alabaster"
html_title = "GridHVAC"
html_static_path: list[str] = []


class RepositoryLinks(SphinxPostTransform):
    """A MyST link to an existing repository path outside docs/ -> a link to that path in the
    checkout (relative to the built page). Runs before MyST's own resolver (priority 9)."""

    default_priority = 8

    def run(self, **kwargs) -> None:
        page_dir = Path(self.app.outdir, self.env.docname).parent
        for node in list(self.document.findall(addnodes.pending_xref)) + list(
                self.document.findall(addnodes.download_reference)):
            if node.get("reftype") != "myst":
                continue
            target = self._outside_path(node)
            if target is None:
                continue
            ref = nodes.reference("", "", internal=False, refuri=os.path.relpath(target, page_dir)
                                  + ("/" if target.is_dir() else ""))
            ref += node.children
            node.replace_self(ref)

    def _outside_path(self, node) -> Path | None:
        """The existing path in the repository, outside docs/, that `node` links to (or None)."""
        written = str(node.get("reftarget", ""))
        if node.get("refdomain") == "doc":           # MyST made a document name of a .md path
            if written in self.env.found_docs:
                return None
            written = written + ".md"
        if "://" in written or written.startswith("#"):
            return None
        source_dir = Path(self.env.doc2path(node.get("refdoc", self.env.docname))).parent
        path = Path(os.path.normpath(written if os.path.isabs(written) else source_dir / written))
        inside_repo = path == REPO or REPO in path.parents
        if not inside_repo or DOCS == path or DOCS in path.parents or not path.exists():
            return None
        return path


def setup(app) -> dict:
    app.add_post_transform(RepositoryLinks)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
