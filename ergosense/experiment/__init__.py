"""Experiment layer: setups, cells, jobs and their files (the Hydra app: ``ergosense.app``)."""
