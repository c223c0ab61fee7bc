"""Studies: the programs behind the ``jaxkin`` command and ``experiments/`` (I/O, reports, figures).

Each module exposes ``main(argv: list[str] | None = None) -> int``.
"""
