"""``python -m sb3_cfp.sources.ogbench generate ...``: see :mod:`sb3_cfp.sources.ogbench.generate`."""

import sys

# Imported under the package name so that spawned workers unpickle functions of the same module.
from sb3_cfp.sources.ogbench.generate import main

sys.exit(main())
