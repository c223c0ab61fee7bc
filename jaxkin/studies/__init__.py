"""Studies: the programs behind the ``jaxkin`` command (I/O, reports, figures).

Each module exposes ``main(argv: list[str] | None = None) -> int``.
"""
