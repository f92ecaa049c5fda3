"""``python -m data_synth ...``: see :mod:`data_synth.cli`."""

import sys

from data_synth.cli import main

sys.exit(main())
