"""Hydra launcher plugins of tactilegcn (``hydra/launcher=stacked``)."""
