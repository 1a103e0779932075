"""The console entry points at the edge: ``ergosense`` (:mod:`.app`) and ``ergosense-collect``
(:mod:`.collect`), with their progress bars, plugin loading and one-line errors."""
