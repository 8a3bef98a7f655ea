"""``python -m sklearn_ihgmm``: the ``ihgmm`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
