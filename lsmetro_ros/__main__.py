"""``python -m lsmetro_ros``: the ``lsmetro`` command line."""
import sys

from lsmetro_ros.cli import main

sys.exit(main())
