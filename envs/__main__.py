"""`python -m envs`: the curated task table; `python -m envs --all`: every task the installed
packages offer, each built once to read its sizes (a minute or two)."""

import sys

from envs.tasks import all_table, table

print(all_table() if "--all" in sys.argv[1:] else table())
