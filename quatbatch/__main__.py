"""``python -m quatbatch``: the ``quatbatch`` command line (see :mod:`quatbatch.cli`)."""

from quatbatch.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
