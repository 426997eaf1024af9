"""Model cards: the JSON beside each committed weight file of ``jdr/learn/weights/``.

A card is what ``benchmark.train`` writes at the end of a run (``card.json``): the model
and its configuration, the training datasets and their ``dataset_id``, the seed, the
steps, the wall time, the device, the git revision, the environment id, the weights'
sha256 and the validation PSNR on the tuning frames. The methods that run jdr's weights
read the expected sha256 from the card, so a damaged weight file (or a card of other
weights) is refused before any work, in one line.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from ..errors import JdrInputError

__all__ = ["WEIGHTS_DIR", "card_path", "read_card", "weight_file"]

#: Where the committed weights and their cards live.
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


def card_path(name: str) -> Path:
    """``jdr/learn/weights/<name>.json``."""
    return WEIGHTS_DIR / f"{name}.json"


@lru_cache(maxsize=8)
def _read(path: str, mtime_ns: int) -> dict:
    try:
        card = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: model card unreadable ({type(exc).__name__})") from None
    if not isinstance(card, dict) or not isinstance(card.get("weights_sha256"), str):
        raise JdrInputError(f"{path}: model card without the weights' sha256")
    return card


def read_card(name: str) -> dict:
    """The model card of the committed weights ``name`` (``JdrInputError`` when missing or damaged)."""
    path = card_path(name)
    if not path.is_file():
        raise JdrInputError(f"{path}: no model card: jdr's {name} weights are not in this checkout "
                            f"(train them: docs/guide/learned.md)")
    return _read(str(path), path.stat().st_mtime_ns)


def weight_file(name: str):
    """The :class:`jdr.methods._torch.WeightFile` of the committed weights ``name``, its digest from its card."""
    from ..methods._torch import WeightFile

    return WeightFile("jdr", f"learn/weights/{name}.pt", read_card(name)["weights_sha256"],
                      f"jdr's {name} (model card jdr/learn/weights/{name}.json)")
