"""``python -m throwlab`` = the ``throwlab`` command."""

import sys

from throwlab.cli import main

sys.exit(main())
