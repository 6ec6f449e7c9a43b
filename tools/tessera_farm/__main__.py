"""``python -m tessera_farm``: the farm's command (tessera_farm.job.main)."""
import sys

from .job import main

sys.exit(main())
