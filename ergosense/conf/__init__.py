"""The Hydra configs of the ``ergosense`` app (packaged with the library)."""
