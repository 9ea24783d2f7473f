"""Web publication: site layout, WebGL viewer, DeepZoom tiles, atomic publish, preview server.

- :func:`publish_bundle` puts a checked bundle online as ``SITE/<id>/`` with the viewer, a
  thumbnail, metadata and a manifest, swapped in atomically; :func:`write_site_index` lists the
  objects; :func:`check_separate` refuses a site that holds or lies inside an input.
- :func:`check_bundle` validates a bundle folder and names the files it is made of: only those,
  regular files read without following any link (:mod:`publish.bundlefiles`), are published;
  :func:`text_problem` is the one rule for every text (the title from ``--title`` or a file);
  :func:`write_pyramid` and
  :func:`tile_image_file` write DeepZoom pyramids with bounded memory.
- :func:`serve_site` previews a site on 127.0.0.1 (Range requests, no traversal).
- The viewer itself is package data under ``publish/viewer/`` (see docs/viewer.md).
"""

from publish.assets import copy_viewer, viewer_dir, viewer_files
from publish.bundle import BundleSummary, check_bundle, read_dzi
from publish.errors import BundleCheckError, MetadataError, PublishError, SiteError
from publish.manifest import build_manifest, read_manifest, sha256_file, verify_manifest, write_manifest
from publish.metadata import normalise_metadata, read_metadata, text_problem
from publish.preview import light_weights, relight, render_preview
from publish.server import make_server, serve_site
from publish.site import PublishResult, check_separate, publish_bundle, validate_object_id
from publish.siteindex import current_version, list_objects, write_site_index
from publish.tiles import deepzoom_level_count, deepzoom_levels, downsample_half, tile_image_file, write_pyramid

__all__ = [
    "BundleCheckError",
    "BundleSummary",
    "MetadataError",
    "PublishError",
    "PublishResult",
    "SiteError",
    "build_manifest",
    "check_bundle",
    "check_separate",
    "copy_viewer",
    "current_version",
    "deepzoom_level_count",
    "deepzoom_levels",
    "downsample_half",
    "light_weights",
    "list_objects",
    "make_server",
    "normalise_metadata",
    "publish_bundle",
    "read_dzi",
    "read_manifest",
    "read_metadata",
    "relight",
    "render_preview",
    "serve_site",
    "sha256_file",
    "text_problem",
    "tile_image_file",
    "validate_object_id",
    "verify_manifest",
    "viewer_dir",
    "viewer_files",
    "write_manifest",
    "write_pyramid",
    "write_site_index",
]
