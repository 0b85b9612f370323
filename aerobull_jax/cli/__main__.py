import sys

from aerobull_jax.cli import main

sys.exit(main())
