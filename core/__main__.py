"""``python -m tessera``: the same command line as the ``tessera`` script."""
from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
