"""One module per ``rtiflow`` subcommand; each exposes ``register(subparsers)``."""
