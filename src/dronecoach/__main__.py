"""`python -m dronecoach`: the dronecoach command line."""

from dronecoach.cli import command

command()
