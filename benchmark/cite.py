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

from jdr.citations import REFERENCES, Reference, bibtex, cff_document, check_format
from jdr.errors import JdrInputError

from ._photo import PHOTO
from ._specs import YORK_DATASET_IDS, _parse_cached, loadable_spec

__all__ = ["Citations", "collect", "render_citations"]

# the harness itself: the thesis, the scores (SSIM, CIEDE2000) and the library whose definitions they follow
_ALWAYS = ("jdr", "lan2020thesis", "wang2004ssim", "sharma2005ciede2000", "vanderwalt2014skimage")


@dataclass
class Citations:
    """The works behind a result file, and what made its rows."""

    keys: list[str]
    bibtex: list[str] = field(default_factory=list)  # plugins' own entries
    notes: list[str] = field(default_factory=list)
    #: what made the rows: ``versions``, ``revisions``, ``environments``, ``datasets`` (name and id)
    release: dict = field(default_factory=dict)

    def software(self) -> Reference:
        """The entry of jdr as these results name it.

        The release(s), revision(s), environment(s) and dataset(s) their rows record, and the repository.
        """
        ref = Reference(REFERENCES["jdr"])
        if not self.release:
            return ref
        versions = self.release.get("versions") or [ref["version"]]
        ref["version"] = " / ".join(versions)
        parts = [f"jdr {' / '.join(versions)} at revision {', '.join(self.release.get('revisions') or ['?'])}"]
        if self.release.get("environments"):
            parts.append(f"environment {', '.join(self.release['environments'])}")
        if self.release.get("datasets"):
            parts.append(f"dataset {', '.join(self.release['datasets'])}")
        ref["note"] = "Results of " + "; ".join(parts)
        revisions = self.release.get("revisions") or []
        if len(revisions) == 1 and revisions[0] and not revisions[0].endswith("+dirty"):
            ref["commit"] = revisions[0]
        if ref.get("url"):
            ref["repository-code"] = ref["url"]
        return ref


def collect(csvs=()) -> Citations:
    """The references of the given bench CSVs (see the module docstring)."""
    from .leaderboard import load_results

    if not csvs:
        return Citations(["jdr", "lan2020thesis", "lan2020arxiv", "york2020dataset"])
    table = load_results(csvs)
    keys, raw, notes = list(_ALWAYS), [], []
    release = dict(versions=sorted(set(table["jdr_version"].astype(str)) - {"", "nan"}),
                   revisions=sorted(set(table["git_rev"].astype(str)) - {"", "nan"}),
                   environments=sorted(set(table["env_id"].astype(str)) - {"", "nan"}),
                   datasets=sorted({f"{d} ({i})" for d, i in zip(table["dataset"], table["dataset_id"])}))
    if len(release["versions"]) > 1:
        notes.append(f"the rows come from {len(release['versions'])} jdr versions ({', '.join(release['versions'])})")
    stale = int((table["stale"] != "").sum()) if "stale" in table else 0
    if stale:
        notes.append(f"{stale} of {len(table)} rows are stale (jdr leaderboard names them): this jdr would compute "
                     "other numbers under their methods' names")
    if table["dataset_id"].isin(YORK_DATASET_IDS).any():
        keys += ["york2020dataset", "lan2020arxiv"]
    if table["map_kind"].isin(["calibrated", "analytic"]).any():
        keys += ["blender", "bradski2000opencv"]  # rendered by jdr render, calibrated with OpenCV
    if (table["protocol"] == "raw").any():  # the raw protocol: noise model, profiles, camera, transform
        keys += ["foi2008noise", "brooks2019unprocessing", "coffin_dcraw", "makitalo2013gat"]
    from jdr.methods import get_method, methods

    unavailable = set(methods(include_unavailable=True)) - set(methods())
    first_params = table.groupby("method")["params"].first()
    for label in sorted(set(table["method"])):
        spec = loadable_spec(label, first_params[label])
        name, _, _ = spec.partition("[")
        if name in unavailable:  # not runnable here, but its works are known
            keys += get_method(name, usable=False).citations()
            continue
        try:
            method = _parse_cached(spec)
        except JdrInputError as exc:
            notes.append(f"method {label}: cannot be loaded here, its references are not listed ({exc})")
            continue
        if method.name == PHOTO:  # a photo pipeline (the photo protocol), not a registered method
            from jdr.photos import photo_citations

            keys += photo_citations(method.params)
            continue
        entry = get_method(method.name)
        keys += entry.citations(method.params)
        raw += [e.strip() + "\n" for e in entry.bibtex if e.strip() not in (r.strip() for r in raw)]
        if not entry.citations(method.params) and not entry.bibtex:
            notes.append(f"method {label}: declares no reference")
    return Citations(list(dict.fromkeys(keys)), raw, notes, release)


def render_citations(citations: Citations, fmt: str = "bibtex") -> str:
    """BibTeX entries, or a CITATION.cff whose references are the works cited."""
    check_format(fmt)
    refs = [citations.software() if k == "jdr" else REFERENCES[k] for k in citations.keys]
    if fmt == "bibtex":
        head = "".join(f"% note: {n}\n" for n in citations.notes)
        return head + "\n".join([bibtex(r) for r in refs] + citations.bibtex)
    extra = []
    if citations.bibtex:
        extra.append(f"{len(citations.bibtex)} plugin reference(s) are declared in BibTeX only: run jdr cite "
                     "--format bibtex for them.")
    return cff_document(refs, extra_notes=extra + citations.notes, software=citations.software())
