"""``python -m nff_vision <domain> <verb> ...``: the ``nff`` command (e.g. under ``torchrun``)."""
import sys

from .cli.main import main

sys.exit(main())
