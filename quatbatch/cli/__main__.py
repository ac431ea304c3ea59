"""``python -m quatbatch.cli``: the same as ``python -m quatbatch``."""

from quatbatch.cli import main

if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
