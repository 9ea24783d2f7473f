"""``rtiflow serve``: preview a site folder on http://127.0.0.1 (never another interface).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog="rtiflow")
>>> _ = register(parser.add_subparsers(dest="command"))
>>> parser.parse_args(["serve", "site", "--port", "8080"]).port
8080
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flows.commands import HelpFormatter, integer
from flows.errors import OptionError


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``serve`` parser."""
    parser = subparsers.add_parser(
        "serve",
        help="preview a published site on 127.0.0.1",
        description="Serve SITE_DIR on 127.0.0.1 only: files inside the site, Range requests, no "
        "listings; until interrupted (Ctrl-C).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("site", type=Path, metavar="SITE_DIR", help="site folder made by rtiflow publish")
    parser.add_argument("--port", type=integer, default=8000, metavar="PORT", help="TCP port (0: any free port)")
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Serve ``args.site`` until interrupted."""
    if not 0 <= args.port <= 65535:
        raise OptionError("--port", f"must be in 0..65535, got {args.port}")
    from publish.server import make_server

    server = make_server(args.site, port=args.port)
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    print(f"serving {args.site} at {url} (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        server.server_close()
    return 0
