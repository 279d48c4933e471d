"""``python -m paidvit`` (used by ``torchrun -m paidvit train ...``)."""

import sys

from .cli import main

sys.exit(main())
