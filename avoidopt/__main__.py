"""``python -m avoidopt`` runs the command line."""

from avoidopt.cli import main

main()
