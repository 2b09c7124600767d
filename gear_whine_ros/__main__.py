"""``python -m gear_whine_ros`` is the ``gear-whine`` command."""

import sys

from gear_whine_ros.cli.main import main

sys.exit(main())
