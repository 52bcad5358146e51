"""``python -m sb3_cfp.sources.robomimic --task lift ...``: see :mod:`sb3_cfp.sources.robomimic.generate`."""

import sys

from sb3_cfp.sources.robomimic.generate import main

sys.exit(main())
