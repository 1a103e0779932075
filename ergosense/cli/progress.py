"""A tqdm progress bar as a solver callback (the app adds it; the library never prints)."""

from __future__ import annotations

from tqdm.auto import tqdm


class TqdmProgress:
    """One bar per solver run, labelled with the solver's name (``ergodic``, ``mo-ss-e``...)."""

    def __init__(self, **tqdm_options):
        self.options = {"leave": False, **tqdm_options}
        self.bar = None

    def on_start(self, state, total: int):
        self.bar = tqdm(total=total, initial=state.iteration, desc=state.name, **self.options)

    def on_step(self, state):
        if self.bar is not None:
            self.bar.update(1)

    def on_end(self, state):
        if self.bar is not None:
            self.bar.close()
            self.bar = None
