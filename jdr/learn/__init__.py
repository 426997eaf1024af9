"""Learning from jdr data: the room where the library's training-time code lives.

Decided before the code arrives, so that it lands in one place (``docs/guide/layout.md``):

- ``jdr.learn.data``: the loader over any jdr dataset folder (rendered, warped, York):
  aligned (pinhole patch, Bayer window, local map, mask, noise) samples, a NumPy
  iterator and a PyTorch ``Dataset``, reproducible streams per worker and rank;
- ``jdr.learn.models``: the network definitions, one module per model, pure PyTorch
  and without weights;
- ``jdr.learn.cards``: model cards (the training data's ids, seed, steps, device,
  revision, environment, validation figures) read and written beside the weights;
- ``jdr/learn/weights/``: the committed weights (each file <= 20 MB) and their cards.

A trained model becomes a method in :mod:`jdr.methods` like any other (a module per
paper: ``ffdnet[weights=jdr]`` in ``zhang2018.py``, a new network in its own module);
the training driver is a study of the harness (``benchmark/train.py``), not library code.
Nothing here imports PyTorch at import time.
"""

__all__: list[str] = []
