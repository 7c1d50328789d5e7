import sys

from qbot_lab.cli import main

sys.exit(main())
