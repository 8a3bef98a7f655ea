"""``python -m sklearn_ihgmm``: the ``ihgmm`` command."""

import sys

from .cli import console_main

if __name__ == "__main__":
    sys.exit(console_main())
