"""One module per ``laserbench`` subcommand; each defines ``add_parser(subparsers)`` and ``run(args)``."""
