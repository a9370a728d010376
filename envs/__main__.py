"""`python -m envs`: print the task table."""

from envs.tasks import table

print(table())
