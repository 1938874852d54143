"""``python -m avoidopt`` runs the command line."""

from avoidopt.launch import main

main()
