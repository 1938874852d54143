"""``python -m avoidopt.cli``."""

from avoidopt.cli import main

main()
