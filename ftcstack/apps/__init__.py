"""The command-line apps: ``ftcstack`` (cli.py) and the fleet launcher (fleet_cli.py)."""
