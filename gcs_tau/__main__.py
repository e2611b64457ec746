import sys

from gcs_tau.cli import main

sys.exit(main())
