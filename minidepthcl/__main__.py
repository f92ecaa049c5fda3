"""``python -m minidepthcl`` = the ``minidepthcl`` command."""

import sys

from minidepthcl.cli import main

sys.exit(main())
