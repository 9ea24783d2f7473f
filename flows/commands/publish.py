"""``rtiflow publish``: put a bundle online as ``SITE_DIR/OBJECT_ID/`` with the viewer.

Every option is checked before anything is read or written, each refusal one line naming the
option (``--id``, ``--title``, ``--keep``, ``--tile-size``), the metadata file and its field, or
the folder: the title follows the same rule whether it comes from ``--title`` or from the
metadata file (:func:`publish.metadata.text_problem`), and the bundle and the metadata file must
lie outside the site (:func:`publish.site.check_separate`).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["publish", "b", "site", "--id", "coin", "--keep", "2", "--tiles"])
>>> args.object_id, args.keep, args.tiles
('coin', 2, True)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flows.commands import HelpFormatter, defaults, integer
from flows.errors import OptionError


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``publish`` parser."""
    parser = subparsers.add_parser(
        "publish",
        help="publish a bundle with its web viewer into a site folder",
        description="Check a relight bundle and publish it as SITE_DIR/OBJECT_ID/ (bundle, viewer, "
        "thumbnail, metadata, manifest with sha256), swapped in atomically; rebuilds SITE_DIR/index.html.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("bundle", type=Path, metavar="BUNDLE_DIR", help="bundle folder (info.json + planes)")
    parser.add_argument("site", type=Path, metavar="SITE_DIR", help="site folder (created if needed)")
    parser.add_argument("--id", dest="object_id", required=True, metavar="OBJECT_ID",
                        help="folder name of the object in the site (letters, digits, . _ -)")
    parser.add_argument("--title", default=None, metavar="TITLE",
                        help=f"title shown by the viewer and the index, at most {defaults.MAX_TITLE_CHARS} characters "
                        "(default: the metadata's title, else the id)")
    parser.add_argument("--metadata", type=Path, default=None, metavar="META.json",
                        help="JSON object: title, object, institution, licence, capture_date, ...")
    parser.add_argument("--keep", type=integer, default=3, metavar="N", help=f"versions of the object to keep (1..{defaults.MAX_KEEP})")
    parser.add_argument("--tiles", action="store_true",
                        help="publish DeepZoom pyramids even for images of 4096 px or less")
    parser.add_argument("--tile-size", type=integer, default=256, metavar="PX", help="tile side of the DeepZoom pyramids")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Publish ``args.bundle`` into ``args.site``."""
    from flows.progress import progress_bar
    from publish.metadata import read_metadata, text_problem
    from publish.site import MAX_KEEP, check_separate, publish_bundle, validate_object_id

    try:
        validate_object_id(args.object_id)
    except ValueError as exc:
        raise OptionError("--id", str(exc)) from None
    if args.keep < 1:
        raise OptionError("--keep", f"must be at least 1, got {args.keep}")
    if args.keep > MAX_KEEP:
        raise OptionError("--keep", f"must be at most {MAX_KEEP}, got {args.keep}")
    if not 16 <= args.tile_size <= 4096:
        raise OptionError("--tile-size", f"must be in 16..4096, got {args.tile_size}")
    if args.title is not None:
        problem = text_problem(args.title.strip(), field="title") or ("" if args.title.strip() else "must not be empty")
        if problem:
            raise OptionError("--title", problem)
    check_separate(args.site, args.bundle, args.metadata)
    metadata = read_metadata(args.metadata) if args.metadata is not None else None
    with progress_bar(f"publishing {args.object_id}") as report:
        result = publish_bundle(
            args.bundle,
            args.site,
            args.object_id,
            title=args.title,
            metadata=metadata,
            keep=args.keep,
            tiles=True if args.tiles else None,
            tile_size=args.tile_size,
            progress=report,
        )
    manifest = result.manifest
    layout = "DeepZoom tiles" if result.tiled else "flat planes"
    print(f"{result.object_dir}/: {result.version} ({manifest['type']}/{manifest['colorspace']} "
          f"{manifest['width']}x{manifest['height']}, {layout}, {len(manifest['files'])} files)")
    if result.removed:
        print(f"removed old versions: {', '.join(result.removed)}")
    for note in result.notes:
        print(f"note: {note}")
    return 0
