import sys

from lsmetro_ros.cli import main

sys.exit(main())
