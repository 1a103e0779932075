"""Experiment layer: setups, cells, jobs and their files (the Hydra app is
:mod:`ergosense.cli.app`)."""
