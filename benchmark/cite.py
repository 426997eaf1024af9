"""``jdr cite``: the references of everything a result file depends on.

For bench CSVs: jdr itself; the thesis (its protocol: Gaussian noise on the
mosaic, the baselines); SSIM (Wang et al. 2004) and scikit-image, which computes
it; the works of every method in the ``method`` column, as each method declares
them when it is registered (a plugin through its function's ``cite``
attribute, BibTeX as text); the York dataset and its paper when the rows are
York's (recognised by fingerprint); Blender for datasets that ``jdr render``
made (their maps come from ``jdr calibrate``); for raw-protocol rows the noise
model, its profiles, the camera model and the variance-stabilising transform. Without CSVs: jdr, the thesis and
the York dataset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from jdr.citations import REFERENCES, bibtex, cff_document, check_format
from jdr.errors import JdrInputError

from ._specs import YORK_DATASET_ID, _parse_cached

__all__ = ["Citations", "collect", "render_citations"]

_ALWAYS = ("jdr", "lan2020thesis", "wang2004ssim", "vanderwalt2014skimage")


@dataclass
class Citations:
    keys: list[str]
    bibtex: list[str] = field(default_factory=list)  # plugins' own entries
    notes: list[str] = field(default_factory=list)


def collect(csvs=()) -> Citations:
    """The references of the given bench CSVs (see the module docstring)."""
    from .leaderboard import load_results

    if not csvs:
        return Citations(["jdr", "lan2020thesis", "lan2020arxiv", "york2020dataset"])
    table = load_results(csvs)
    keys, raw, notes = list(_ALWAYS), [], []
    if (table["dataset_id"] == YORK_DATASET_ID).any():
        keys += ["york2020dataset", "lan2020arxiv"]
    if table["map_kind"].isin(["calibrated", "analytic"]).any():
        keys += ["blender", "bradski2000opencv"]  # rendered by jdr render, calibrated with OpenCV
    if (table["protocol"] == "raw").any():  # the raw protocol: noise model, profiles, camera, transform
        keys += ["foi2008noise", "brooks2019unprocessing", "coffin_dcraw", "makitalo2013gat"]
    from jdr.methods import get_method, methods

    unavailable = set(methods(include_unavailable=True)) - set(methods())
    for spec in sorted(set(table["method"])):
        name, _, _ = spec.partition("[")
        if name in unavailable:  # not runnable here, but its works are known
            keys += get_method(name, usable=False).citations()
            continue
        try:
            method = _parse_cached(spec)
        except JdrInputError as exc:
            notes.append(f"method {spec}: cannot be loaded here, its references are not listed ({exc})")
            continue
        entry = get_method(method.name)
        keys += entry.citations(method.params)
        raw += [e.strip() + "\n" for e in entry.bibtex if e.strip() not in (r.strip() for r in raw)]
        if not entry.citations(method.params) and not entry.bibtex:
            notes.append(f"method {spec}: declares no reference")
    return Citations(list(dict.fromkeys(keys)), raw, notes)


def render_citations(citations: Citations, fmt: str = "bibtex") -> str:
    """BibTeX entries, or a CITATION.cff whose references are the works cited."""
    check_format(fmt)
    refs = [REFERENCES[k] for k in citations.keys]
    if fmt == "bibtex":
        head = "".join(f"% note: {n}\n" for n in citations.notes)
        return head + "\n".join([bibtex(r) for r in refs] + citations.bibtex)
    extra = []
    if citations.bibtex:
        extra.append(f"{len(citations.bibtex)} plugin reference(s) are declared in BibTeX only: run jdr cite "
                     "--format bibtex for them.")
    return cff_document(refs, extra_notes=extra + citations.notes)
