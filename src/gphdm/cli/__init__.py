"""The ``gphdm`` command line (the public surface in README.md): ``demo``, ``train``, ``evaluate``, ``generate``, ``explore``, ``plot``, ``compare``,
``embed``, ``recognize``.

Entry point :func:`gphdm.cli.main.main` (``main(argv=None) -> int``), also run by ``python -m gphdm.cli.main``
and the ``gphdm`` console script. See ``docs/cli.md`` or ``gphdm COMMAND --help``.
"""


def main(argv=None) -> int:
    """Run the command line; see :func:`gphdm.cli.main.main`."""
    from gphdm.cli.main import main as _main

    return _main(argv)


__all__ = ["main"]
