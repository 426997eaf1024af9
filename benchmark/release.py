"""``make results``: rebuild every committed result in ``results/`` at the current version.

Each file in ``results/`` comes from one step of :data:`STEPS`: the commands
written beside it in ``results/README.md``, renders and calibrations included
(the ``data-*`` steps, which other steps need). ``python -m benchmark.release``
prints the plan (each step, whether it is done at this version, and its time
estimate: the last measured wall time, else the estimate written here for 2 cores),
then runs what is left, step by step:

- **from nothing**: a step that starts moves the files it writes to
  ``out/release-superseded/`` (nothing is deleted), so no row of an older version
  survives in a new file;
- **resumable**: the state of every step and command is kept in
  ``results/RELEASE.json`` (written after each command, temporary file + rename);
  an interrupted step resumes where it stopped (``jdr render`` and ``jdr bench`` skip
  finished work), a finished one is skipped while the code *its commands run* is unchanged
  (:mod:`benchmark._release_code`: the files of the methods it runs, and the shared code);
- **incremental**: a step where only its methods' files changed re-runs in place
  (``changed``): its benches keep their current rows and recompute those whose method's code
  changed (``--redo-changed``), its tables are made again; a step whose shared code changed
  (``stale``) starts from nothing, and so does a step that reads what a re-run step makes;
  the plan says why each step runs;
- ``--only NAME[,NAME]`` runs those steps (and the data steps they need);
  ``--redo`` runs them again from nothing even where done (a clone carries the
  release's state, so this is how it reproduces a committed file); a done step whose
  outputs are gone runs again by itself, and a dataset whose folder is gone (a clone has no
  ``data/``) is rendered again where a step to run needs it;
  ``--plan`` prints the plan and stops; ``--check`` checks ``results/`` and stops.

At the end (and after ``--check``) it writes ``results/RELEASE.md``: the version,
git revision(s), environment ids, date, machine, each command with its wall time,
and a check that every CSV in ``results/`` comes from this one release: every row
made by this version, none stale (:func:`benchmark.leaderboard.stale_reasons`),
and no code change between the revisions that made them and this one
(``git diff`` over :data:`benchmark.revision.CODE_PATHSPEC`: the code less this driver, whose
commands each step records instead).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from jdr.errors import JdrInputError
from jdr.files import atomic_path, check_output_dir

from .revision import code_changed

__all__ = ["Step", "STEPS", "plan", "run", "check_results", "write_release_notes", "main"]

ROOT = Path(__file__).resolve().parent.parent
STATE = "RELEASE.json"
NOTES = "RELEASE.md"

_PNP = ("joint[config=pnp,prior=ffdnet],joint[config=pnp,prior=ffdnet,iterations=1],joint[config=pnp,prior=nlm]")
_JOINTNESS = f"ffdnet,nlm,{_PNP}"
#: The joint solver with jdr's prior (weights=jdr) on York's tuning frames: the direct formulation it was trained
#: for at three noise factors, the annealed forward solver, and the published prior in both
_PNP_TUNING = ",".join(["joint[config=pnp,prior=ffdnet,formulation=direct,noise_level=map]"]
                       + [f"joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map{factor}]"
                          for factor in ("", ",noise_factor=0.9", ",noise_factor=1.15")]
                       + ["joint[config=pnp,prior=ffdnet]", "joint[config=pnp,prior=ffdnet,weights=jdr]"])
#: What the tuning frames chose, on the untuned ones
_PNP_TRAINED = "joint[config=pnp,prior=ffdnet,weights=jdr,formulation=direct,noise_level=map]"


@dataclass(frozen=True)
class Step:
    """One part of the release: shell commands run from the repository root, in order.

    ``estimate_s``: the wall time on the project's 2-core machines, measured where the step has run
    (jdr 0.2.0's release: RELEASE.json), else estimated from earlier runs of its commands.

    ``outputs`` are paths under ``results/`` (files or folders) that the step writes;
    ``folders`` are folders outside it (relative to the repository root) that it makes from
    nothing, such as a ``data-*`` step's dataset. Both are moved aside when the step starts. ``needs``
    names steps that must be done first; ``york`` / ``kodak``: it reads that external
    dataset (``{york}`` / ``{kodak}`` in a command).
    """

    name: str
    commands: tuple[str, ...]
    outputs: tuple[str, ...] = ()
    folders: tuple[str, ...] = ()
    needs: tuple[str, ...] = ()
    estimate_s: float = 60.0
    york: bool = False
    kodak: bool = False
    note: str = ""


def _bench_leaderboards(csv_name: str, *extra: str) -> tuple[str, ...]:
    return (f"jdr leaderboard results/{csv_name}.csv --out results/{csv_name}_leaderboard.md",) + extra


#: The trained models beside their published-weight rivals, as the training table's sets off York bench them.
_TRAINED_BOARD = f"ffdnet,ffdnet[weights=jdr],joint[config=pnp,prior=ffdnet],{_PNP_TRAINED},jdrnet,ffdnet_demosaicnet"

STEPS: tuple[Step, ...] = (
    # --- datasets ------------------------------------------------------------------------------------------
    Step("data-default", ("jdr render --out data/default --preset default", "jdr calibrate data/default"),
         folders=("data/default",), estimate_s=200,
         note="the default preset (what make demo renders), 5 scenes x 2 poses, 256 px"),
    Step("data-paper", ("jdr render --out data/paper --preset paper", "jdr calibrate data/paper"),
         folders=("data/paper",), estimate_s=10500,
         note="430 views at 512 px (9718 s of rendering measured with 0.1's boards)"),
    Step("data-multifov", ("jdr render --out data/multifov --preset multifov", "jdr calibrate data/multifov"),
         folders=("data/multifov",), estimate_s=3300),
    # --- the default preset ----------------------------------------------------------------------------------
    Step("default", (
        "jdr bench --data data/default --name demo --workers 2 --out results/default.csv",
        "jdr bench --data data/default --name demo --methods bm3d,demosaicnet,ffdnet,ffdnet_demosaicnet "
        "--workers 2 --out results/default.csv",
    ) + _bench_leaderboards("default"),
         outputs=("default.csv", "default.env.json", "default_leaderboard.md"), needs=("data-default",),
         estimate_s=400),
    Step("default_raw", (
        "jdr bench --data data/default --name demo --protocol raw --noise bright --noise indoor --noise dim "
        "--noise dark --methods 'bilinear,hql,menon2007,opencv_ea,nlm,nlm[vst=false],joint,joint[vst=false],"
        "joint[config=guided],joint[config=guided,vst=false],joint[config=thesis],bm3d,demosaicnet,ffdnet,"
        "ffdnet[vst=false],ffdnet_demosaicnet' --workers 2 --out results/default_raw.csv",
        "jdr leaderboard results/default.csv results/default_raw.csv --out results/default_raw_leaderboard.md",
    ), outputs=("default_raw.csv", "default_raw.env.json", "default_raw_leaderboard.md"),
         needs=("data-default", "default"), estimate_s=400),
    Step("noise_estimation", ("python -m benchmark.studies.noise_estimation data/default "
                              "--out results/noise_estimation.csv",),
         outputs=("noise_estimation.csv", "noise_estimation.env.json"), needs=("data-default",), estimate_s=10),
    Step("scaling", ("python -m benchmark.studies.scaling --data data/default --out results/scaling.csv",),
         outputs=("scaling.csv", "scaling.env.json"), needs=("data-default",), estimate_s=600),
    Step("jointness_default_raw", (
        "jdr bench --data data/default --name demo --protocol raw --noise indoor --noise dark --workers 2 "
        f"--out results/jointness_default_raw.csv --methods 'ffdnet,nlm,bm3d,{_PNP},joint[config=pnp,prior=bm3d]'",
        "jdr leaderboard results/jointness_default_raw.csv --out results/jointness_default_raw_leaderboard.md",
    ), outputs=("jointness_default_raw.csv", "jointness_default_raw.env.json",
                "jointness_default_raw_leaderboard.md"), needs=("data-default",), estimate_s=700),
    # --- York ------------------------------------------------------------------------------------------------
    Step("york", (
        "jdr bench --york {york} --workers 2 --out results/york.csv",
        "jdr bench --york {york} --methods bm3d,demosaicnet,ffdnet,ffdnet_demosaicnet --workers 2 "
        "--out results/york.csv",
        "jdr leaderboard results/york.csv --out results/york_leaderboard.md",
        "jdr leaderboard results/york.csv --by scene --out results/york_leaderboard_by_scene.md",
        "jdr leaderboard results/york.csv --frames 1-5,7-9,11-21 --out results/york_leaderboard_untuned.md",
        "jdr leaderboard results/york.csv --frames 1-5,7-9,11-21 --sigmas 5,10,15,20 --max-seconds 1.5 "
        "--out results/york_fast_class_untuned.md",
    ), outputs=("york.csv", "york.env.json", "york_leaderboard.md", "york_leaderboard_by_scene.md",
                "york_leaderboard_untuned.md", "york_fast_class_untuned.md"), york=True, estimate_s=9000),
    Step("jointness_york", (
        "jdr bench --york {york} --frames 1-5,7-9,11-21 --sigmas 5,10,15,20 --workers 2 "
        f"--out results/jointness_york.csv --methods '{_JOINTNESS}'",
        "jdr bench --york {york} --frames 1,11 --sigmas 5,15 --timeout 900 --workers 2 "
        "--out results/jointness_york.csv --methods 'bm3d,joint[config=pnp,prior=bm3d]'",
        "jdr leaderboard results/york.csv results/jointness_york.csv --frames 1-5,7-9,11-21 --sigmas 5,10,15,20 "
        "--out results/jointness_york_leaderboard_untuned.md",
        "jdr report results/york.csv --york {york} --out results/york_report --jointness results/jointness_york.csv",
    ), outputs=("jointness_york.csv", "jointness_york.env.json", "jointness_york_leaderboard_untuned.md",
                "york_report"), needs=("york",), york=True, estimate_s=6000),
    Step("prior_ablation", ("python -m benchmark.studies.prior_ablation --york {york} "
                            "--out results/prior_ablation.csv --sigmas 10,15,20",),
         outputs=("prior_ablation.csv", "prior_ablation.env.json"), york=True, estimate_s=1800),
    # --- the paper preset ------------------------------------------------------------------------------------
    Step("paper", (
        "jdr bench --data data/paper --name paper --workers 2 --out results/paper.csv "
        "--methods 'bilinear,hql,menon2007,opencv_ea,nlm,nlm_bayer,joint,joint[config=guided],"
        "demosaicnet,ffdnet,ffdnet_demosaicnet'",
        "jdr bench --data data/paper --name paper --methods bm3d --frames 1-3 --workers 2 --out results/paper.csv",
        "jdr leaderboard results/paper.csv --out results/paper_leaderboard.md",
        "jdr leaderboard results/paper.csv --by scene --sigmas 0,15 --out results/paper_leaderboard_by_scene.md",
        "jdr leaderboard results/paper.csv --frames 1-3 --out results/paper_leaderboard_frames1-3.md",
        "jdr report results/paper.csv --data data/paper --out results/paper_report",
    ), outputs=("paper.csv", "paper.env.json", "paper_leaderboard.md", "paper_leaderboard_by_scene.md",
                "paper_leaderboard_frames1-3.md", "paper_report"), needs=("data-paper",), estimate_s=5400),
    Step("paper_raw", (
        "jdr bench --data data/paper --name paper --protocol raw --noise bright --noise indoor --noise dark "
        "--workers 2 --out results/paper_raw.csv",
        "jdr leaderboard results/paper_raw.csv --out results/paper_raw_leaderboard.md",
        "jdr leaderboard results/paper_raw.csv --by scene --out results/paper_raw_leaderboard_by_scene.md",
    ), outputs=("paper_raw.csv", "paper_raw.env.json", "paper_raw_leaderboard.md",
                "paper_raw_leaderboard_by_scene.md"), needs=("data-paper",), estimate_s=7200),
    Step("jointness_paper", (
        "jdr bench --data data/paper --name paper --frames 1-3 --sigmas 5,10,15,20 --workers 2 "
        f"--out results/jointness_paper.csv --methods '{_JOINTNESS}'",
        "jdr leaderboard results/jointness_paper.csv --out results/jointness_paper_leaderboard.md",
    ), outputs=("jointness_paper.csv", "jointness_paper.env.json", "jointness_paper_leaderboard.md"),
         needs=("data-paper",), estimate_s=900),
    # --- multifov --------------------------------------------------------------------------------------------
    Step("multifov", (
        "jdr bench --data data/multifov --sigmas 15 --workers 2 --out results/multifov.csv",
        "jdr bench --data data/multifov --sigmas 15 --methods bm3d,demosaicnet,ffdnet,ffdnet_demosaicnet "
        "--workers 2 --out results/multifov.csv",
        "jdr leaderboard results/multifov.csv --thesis 5.1 --out results/multifov_leaderboard.md",
        "jdr leaderboard results/multifov.csv --by scene --thesis 5.1 --out results/multifov_leaderboard_by_scene.md",
    ), outputs=("multifov.csv", "multifov.env.json", "multifov_leaderboard.md", "multifov_leaderboard_by_scene.md"),
         needs=("data-multifov",), estimate_s=1700),
    Step("jointness_multifov", (
        "jdr bench --data data/multifov --sigmas 5,15 --workers 2 --out results/jointness_multifov.csv "
        f"--methods '{_JOINTNESS}'",
        "jdr leaderboard results/jointness_multifov.csv --out results/jointness_multifov_leaderboard.md",
    ), outputs=("jointness_multifov.csv", "jointness_multifov.env.json", "jointness_multifov_leaderboard.md"),
         needs=("data-multifov",), estimate_s=1200),
    # --- derived tables --------------------------------------------------------------------------------------
    # the trained pair (jdr's prior against jdr's separate fine-tune) from the training_york step's files
    Step("jointness", (
        "python -m benchmark.jointness results/jointness_york.csv results/jointness_default_raw.csv "
        "results/jointness_multifov.csv results/jointness_paper.csv results/training_york.csv "
        "results/training_pnp_york.csv --out results/jointness.csv --markdown results/jointness.md",
    ), outputs=("jointness.csv", "jointness.env.json", "jointness.md"),
         needs=("jointness_york", "jointness_default_raw", "jointness_multifov", "jointness_paper", "training_york"),
         estimate_s=30),
    Step("fast_class", (
        "jdr leaderboard results/default.csv results/default_raw.csv results/paper.csv results/paper_raw.csv "
        "results/multifov.csv --sigmas 5,10,15,20 --max-seconds 1.5 --out results/fast_class_leaderboard.md",
    ), outputs=("fast_class_leaderboard.md",), needs=("default", "default_raw", "paper", "paper_raw", "multifov"),
         estimate_s=30),
    # --- studies ---------------------------------------------------------------------------------------------
    Step("kodak24", ("python -m benchmark.studies.kodak24 --kodak {kodak} --out results/kodak24.csv",),
         outputs=("kodak24.csv", "kodak24.env.json"), kodak=True, estimate_s=100),
    # Real photographs through a 180 deg fisheye (jdr warp): the board on images nobody rendered.
    Step("kodak24_fisheye", (
        "jdr warp {kodak} --out data/kodak24_fisheye --quiet",
        "jdr bench --data data/kodak24_fisheye --name kodak24_fisheye --workers 2 --quiet "
        "--out results/kodak24_fisheye.csv",
        "jdr bench --data data/kodak24_fisheye --name kodak24_fisheye --workers 2 --quiet "
        "--methods demosaicnet,ffdnet,ffdnet_demosaicnet --out results/kodak24_fisheye.csv",
    ) + _bench_leaderboards("kodak24_fisheye"),
         outputs=("kodak24_fisheye.csv", "kodak24_fisheye.env.json", "kodak24_fisheye_leaderboard.md"),
         folders=("data/kodak24_fisheye",), kodak=True, estimate_s=1000),
    Step("speed_learned", ("python -m benchmark.studies.speed_learned --sizes 512,1024 --repeats 3 "
                           "--out results/speed_learned.csv",),
         outputs=("speed_learned.csv", "speed_learned.env.json"), estimate_s=200),
    Step("speed_jointness", ("python -m benchmark.studies.speed_learned --sizes 512 --repeats 3 "
                             "--out results/speed_jointness.csv --methods '" + _PNP.replace("],", "];")
                             + ";joint[config=pnp,prior=nlm,iterations=1]'",),
         outputs=("speed_jointness.csv", "speed_jointness.env.json"), estimate_s=100),
    # The speed table (issue 47): start-up, every method at 512 and 1024 px, the PnP curve, the test suite
    Step("speed", ("python -m benchmark.studies.speed --york {york} --out results/speed.csv "
                   "--markdown results/speed.md",),
         outputs=("speed.csv", "speed.env.json", "speed.md"), york=True, estimate_s=3000),
    Step("calibration", (
        "python -m benchmark.studies.calibration_accuracy --tune 0,11 --seeds 101,102,103,104,105 "
        "--rules none,global,global-linear,frac:0.15,frac:0.2,frac:0.25,frac:0.3 --cache data/boards "
        "--board-samples 8 --board-denoise --out results/calibration_accuracy.csv",
        "python -m benchmark.studies.calibration_accuracy --tune 0,11 --seeds 101,102,103,104,105 --cache data/boards "
        "--board-samples 8 --no-board-denoise --rules global,global-linear "
        "--out results/calibration_linear_corners.csv",
        "python -m benchmark.studies.calibration_accuracy --tune 11 --seeds 101,102,103,104,105 --cache data/boards "
        "--no-board-denoise --board-samples 64 --rules global,global-linear "
        "--out results/calibration_linear_corners_spp64.csv",
        "python -m benchmark.studies.calibration_accuracy --preset default --tune 0,11 --seeds 101,102,103,104,105 "
        "--cache data/boards --board-samples 8 --board-denoise --rules none,global,global-linear "
        "--out results/calibration_default_preset.csv",
        "python -m benchmark.studies.calibration_accuracy --preset default --tune 0,11 --seeds 101,102,103,104,105 "
        "--cache data/boards --no-board-denoise --board-samples 64 --rules none,global,global-linear "
        "--out results/calibration_default_preset_spp64.csv",
    ), outputs=("calibration_accuracy.csv", "calibration_linear_corners.csv", "calibration_linear_corners_spp64.csv",
                "calibration_default_preset.csv", "calibration_default_preset_spp64.csv",
                "calibration_accuracy.env.json", "calibration_linear_corners.env.json",
                "calibration_linear_corners_spp64.env.json", "calibration_default_preset.env.json",
                "calibration_default_preset_spp64.env.json"),
         folders=("data/boards",), estimate_s=10800,
         note="board sets rendered into data/boards (2-12 min each), then reused by calibration_uncertainty"),
    Step("calibration_uncertainty", (
        "python -m benchmark.studies.calibration_accuracy --tune 0 --seeds 11,101,102 --rules global "
        "--cache data/boards --board-samples 8 --board-denoise --out results/calibration_uncertainty.csv",
        "python -m benchmark.studies.calibration_accuracy --tune 0 --seeds 11,101,102,103,104,105 --rules global "
        "--cache data/boards --board-samples 8 --no-board-denoise --out results/calibration_uncertainty_no_oidn.csv",
    ), outputs=("calibration_uncertainty.csv", "calibration_uncertainty_no_oidn.csv",
                "calibration_uncertainty.env.json", "calibration_uncertainty_no_oidn.env.json"),
         estimate_s=900, note="after calibration, whose data/boards it reuses (else it renders the sets "
                              "it lacks: about 65 min)"),
    Step("twin_resampling", (
        "python -m benchmark.studies.twin_resampling --size 320x240 --samples 16 --lenses 'equisolid;equidistant' "
        "--out results/twin_resampling.csv",
        "python -m benchmark.studies.twin_resampling --size 320x240 --samples 16 --lenses 'equisolid;equidistant' "
        "--no-dof --out results/twin_resampling_no_dof.csv",
    ), outputs=("twin_resampling.csv", "twin_resampling_no_dof.csv", "twin_resampling.env.json",
                "twin_resampling_no_dof.env.json"), estimate_s=600),
    Step("render_speed", (
        "python -m benchmark.studies.render_speed --preset paper --out results/render_speed.csv",
        "python -m benchmark.studies.render_speed --preset paper --levers room --out results/render_levers.csv",
    ), outputs=("render_speed.csv", "render_levers.csv", "render_speed.env.json", "render_levers.env.json"),
         estimate_s=2400),
    Step("train_throughput", ("python -m benchmark.studies.train_throughput --views 40 --work data/train_throughput "
                              "--out results/train_throughput.csv --content-out results/train_content.csv",),
         outputs=("train_throughput.csv", "train_throughput.env.json", "train_content.csv", "train_content.env.json"),
         needs=("data-default",), estimate_s=1000),
    Step("huge_csv", ("python -m benchmark.studies.huge_csv --rows 500000 --out results/huge_csv.csv",),
         outputs=("huge_csv.csv", "huge_csv.env.json"), estimate_s=200),
    # jdr's committed weights (jdr/learn/weights/, trained by benchmark.train) on York: the tuning frames that
    # chose their options, then the untuned ones
    Step("training_york", ("jdr bench --york {york} --frames 6,10 --workers 2 --out results/training_tuning.csv "
                           "--methods 'ffdnet,ffdnet[weights=jdr],ffdnet[weights=jdr,noise_factor=0.9],"
                           "ffdnet[weights=jdr,noise_factor=1.15]'",
                           "jdr bench --york {york} --frames 1-5,7-9,11-21 --workers 2 --out "
                           "results/training_york.csv --methods 'ffdnet,ffdnet[weights=jdr]'",
                           f"jdr bench --york {{york}} --frames 6,10 --workers 2 --out results/training_pnp_tuning.csv "
                           f"--methods '{_PNP_TUNING}'",
                           "jdr bench --york {york} --frames 1-5,7-9,11-21 --workers 2 --out "
                           f"results/training_pnp_york.csv --methods '{_PNP_TRAINED}'",
                           "jdr bench --york {york} --frames 6,10 --workers 2 --out results/training_tuning.csv "
                           "--methods jdrnet",
                           "jdr bench --york {york} --frames 1-5,7-9,11-21 --workers 2 --out "
                           "results/training_york.csv --methods jdrnet"),
         outputs=("training_tuning.csv", "training_tuning.env.json", "training_york.csv", "training_york.env.json",
                  "training_pnp_tuning.csv", "training_pnp_tuning.env.json", "training_pnp_york.csv",
                  "training_pnp_york.env.json"),
         york=True, estimate_s=3300),
    Step("training", ("python -m benchmark.studies.training_table --york results/training_york.csv,"
                      "results/jointness_york.csv,results/training_pnp_york.csv,results/training_tuning.csv,"
                      "results/training_pnp_tuning.csv --counterparts results/york.csv "
                      "--set default_raw=results/training_default_raw.csv "
                      "--set kodak24_fisheye=results/training_kodak24_fisheye.csv "
                      "--set multifov=results/training_multifov.csv --set paper=results/training_paper.csv "
                      "--out results/training.csv",
                      "jdr leaderboard results/york.csv results/jointness_york.csv results/training_york.csv "
                      "results/training_pnp_york.csv --frames 1-5,7-9,11-21 --out results/york_trained_leaderboard.md"),
         outputs=("training.csv", "training.env.json", "training.md", "york_trained_leaderboard.md"),
         needs=("training_york", "jointness_york", "york", "training_default_raw", "training_kodak24_fisheye",
                "training_multifov", "training_paper"),
         york=True, estimate_s=30),
    # jdr's weights off York: plain Kodak24 AWGN (what the fine-tunes are not for), the default set's raw noise,
    # and real photos warped through a fisheye lens
    Step("training_kodak24", ("python -m benchmark.studies.kodak24 --kodak {kodak} --out results/kodak24_weights.csv "
                              "--weights published,jdr,jdr_prior --sigmas 15,25 --no-demosaick",),
         outputs=("kodak24_weights.csv", "kodak24_weights.env.json"), kodak=True, estimate_s=300),
    Step("training_default_raw", ("jdr bench --data data/default --name demo --protocol raw --noise indoor --noise dark "
                                  "--workers 2 --out results/training_default_raw.csv --methods "
                                  f"'ffdnet,ffdnet[weights=jdr],joint[config=pnp,prior=ffdnet],{_PNP_TRAINED},jdrnet'",),
         outputs=("training_default_raw.csv", "training_default_raw.env.json"), needs=("data-default",),
         estimate_s=300),
    Step("training_kodak24_fisheye", ("jdr bench --data data/kodak24_fisheye --name kodak24_fisheye --workers 2 --quiet "
                                      "--out results/training_kodak24_fisheye.csv --methods "
                                      f"'ffdnet,ffdnet[weights=jdr],{_PNP_TRAINED},jdrnet,ffdnet_demosaicnet'",),
         outputs=("training_kodak24_fisheye.csv", "training_kodak24_fisheye.env.json"), needs=("kodak24_fisheye",),
         estimate_s=900),
    Step("training_multifov", ("jdr bench --data data/multifov --sigmas 15 --workers 2 "
                               "--out results/training_multifov.csv --methods "
                               f"'{_TRAINED_BOARD}'",),
         outputs=("training_multifov.csv", "training_multifov.env.json"), needs=("data-multifov",),
         estimate_s=900),
    # the paper preset's poses 1-3 (21 images at 512 px, calibrated map), as the jointness table reads them
    Step("training_paper", ("jdr bench --data data/paper --name paper --frames 1-3 --workers 2 "
                            "--out results/training_paper.csv --methods "
                            f"'{_TRAINED_BOARD}'",),
         outputs=("training_paper.csv", "training_paper.env.json"), needs=("data-paper",), estimate_s=1500),
    # The photo protocol: what jdr rectify makes of a demosaicked photo, on York's untuned frames
    Step("york_photo", ("jdr bench --york {york} --frames 1-5,7-9,11-21 --protocol photo --workers 2 "
                        "--out results/york_photo.csv",),
         outputs=("york_photo.csv", "york_photo.env.json"), york=True, estimate_s=600),
    Step("first_joint", ("python -m benchmark.studies.first_joint --out results/first_joint.csv",),
         outputs=("first_joint.csv", "first_joint.env.json"), estimate_s=90),
    # What a change to one file costs the next release (the per-step code records), from this release's times
    Step("incremental_plan", ("python -m benchmark.studies.incremental_plan --out results/incremental_plan.csv "
                              "--change jdr/methods/gharbi2016.py,jdr/methods/jdrnet.py,jdr/methods/dabov2007.py,"
                              "jdr/methods/buades2005.py,jdr/maps.py",),
         outputs=("incremental_plan.csv", "incremental_plan.env.json"), estimate_s=30),
)


# --- state ---------------------------------------------------------------------------------------------------

def _version() -> str:
    import jdr

    return jdr.__version__


def _revision() -> str:
    from .revision import git_revision

    return git_revision()


def load_state(results: Path) -> dict:
    path = results / STATE
    if not path.exists():
        return {"steps": {}}
    try:
        state = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: unreadable release state ({type(exc).__name__}); move it away to start "
                            "afresh") from None
    if not isinstance(state, dict) or not isinstance(state.get("steps"), dict):
        raise JdrInputError(f"{path}: not a release state file (no \"steps\")")
    for name, record in state["steps"].items():
        problem = _record_problem(record)
        if problem:
            raise JdrInputError(f"{path}: damaged release state: step '{name}' {problem}; restore the file from git "
                                "or move it away to start afresh")
    return state


def _real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and value == value and value >= 0


#: The text fields of a step's record.
_RECORD_TEXT = ("version", "git_rev", "env_id", "source", "started", "finished")


def _record_problem(record) -> str:
    """What is wrong with one step's record of the release state ("" when nothing): checked before any use."""
    if not isinstance(record, dict):
        return f"is {type(record).__name__}, not a record"
    if record.get("status") not in ("done", "running"):
        return f"has status {record.get('status')!r} (done or running)"
    bad = [k for k in _RECORD_TEXT if k in record and not isinstance(record[k], str)]
    if bad:
        return f"has {', '.join(bad)} that {'is' if len(bad) == 1 else 'are'} not text"
    if "wall_s" in record and not _real(record["wall_s"]):
        return f"has wall_s {record['wall_s']!r} (a number of seconds)"
    templates = record.get("templates", [])
    if not isinstance(templates, list) or not all(isinstance(c, str) for c in templates):
        return "has templates that are not a list of commands"
    commands = record.get("commands", [])
    if not isinstance(commands, list):
        return f"has commands of type {type(commands).__name__} (a list)"
    for command in commands:
        if not (isinstance(command, dict) and isinstance(command.get("command"), str)
                and isinstance(command.get("rc"), int) and _real(command.get("wall_s"))):
            return f"has a command record {command!r} without its command, rc and wall_s"
    files = record.get("files", {})
    if not isinstance(files, dict) or not all(isinstance(f, dict) and isinstance(f.get("sha256"), str)
                                              for f in files.values()):
        return "has files that are not records of a sha256 each"
    return ""


def _save_state(results: Path, state: dict) -> None:
    with atomic_path(results / STATE) as tmp:
        tmp.write_text(json.dumps(state, indent=1, sort_keys=True) + "\n")


def _source() -> str:
    """The digest of the code that computes results.

    This driver is left out (it only runs the commands each step records, and a changed command makes its step
    stale by itself).
    """
    from jdr.cluster import source_digest

    from .revision import NOT_CODE

    return source_digest(exclude=NOT_CODE)


def step_status(step: Step, state: dict, version: str, source: str | None = None, code: dict | None = None) -> str:
    """A step's status: ``done``, ``running``, ``changed``, ``stale`` or ``todo`` (:func:`stale_because` says why).

    ``done``: its commands and the code they run unchanged since (:func:`benchmark._release_code.step_code`),
    and the steps it needs not run again since; ``running``: started so, not finished; ``changed``: done or
    started, and only the files of methods it runs changed since (it re-runs in place, recomputing those rows);
    ``stale``: anything else changed (it runs again from nothing). A step whose needs ran again since is
    ``changed`` where they ran in place and ``stale`` where one ran from nothing. A record from before jdr 0.3 (no code
    record) is judged by its version and the digest of all the code instead.
    """
    return _judge(step, state, version, source, code)[0]


def stale_because(step: Step, state: dict, version: str, source: str | None = None, code: dict | None = None) -> str:
    """Why a step is not ``done`` ("" when it is, or has never run)."""
    return _judge(step, state, version, source, code)[1]


def code_id(record: dict | None) -> str:
    """What a step's dependants record of it: the digest of the code it ran ("" when it has not run so)."""
    import hashlib

    if not record or not isinstance(record.get("code"), dict):
        return ""
    return hashlib.sha256(json.dumps(record["code"], sort_keys=True).encode()).hexdigest()[:16]


def _judge(step: Step, state: dict, version: str, source: str | None, code: dict | None) -> tuple[str, str]:
    from ._release_code import code_changes, step_code

    record = state["steps"].get(step.name)
    if not record:
        return "todo", ""
    if "templates" in record and record["templates"] != list(step.commands):
        return "stale", "its commands changed"
    if not isinstance(record.get("code"), dict):  # a record from before jdr 0.3
        if record.get("version") != version:
            return "stale", f"made by jdr {record.get('version') or '?'}"
        if record.get("source"):
            changed = record["source"] != (source or _source())
        else:
            changed = bool(code_changed(record.get("git_rev", "")))
        if changed:
            return "stale", "the code changed (a record without per-step code)"
        return ("done" if record.get("status") == "done" else "running"), ""
    shared, files = code_changes(record["code"], code or step_code(step.commands))
    if shared:
        return "stale", "code every row of it depends on changed"
    moved = [n for n in step.needs if code_id(state["steps"].get(n)) != record.get("needs", {}).get(n)]
    if moved and record.get("status") == "done":
        anew = [n for n in moved if not (state["steps"].get(n) or {}).get("in_place")]
        if anew:  # what it read was made from nothing (a dataset rendered again): so is it
            return "stale", f"{', '.join(anew)} ran again since, from nothing"
        return "changed", f"{', '.join(moved)} ran again since, in place"
    if files:
        shown = ", ".join(files[:3]) + (f" and {len(files) - 3} more" if len(files) > 3 else "")
        return "changed", f"{shown} changed"
    return ("done" if record.get("status") == "done" else "running"), ""


# --- the plan ------------------------------------------------------------------------------------------------

@dataclass
class Plan:
    order: list[Step]
    status: dict[str, str]
    estimate: dict[str, float]
    skipped: dict[str, str] = field(default_factory=dict)  # step -> why it cannot run here
    reasons: dict[str, str] = field(default_factory=dict)  # step -> why it runs (stale, changed)
    codes: dict[str, dict] = field(default_factory=dict)  # step -> the code it runs (recorded when it does)

    def seconds_left(self) -> float:
        return sum(self.estimate[s.name] for s in self.order if self.status[s.name] != "done"
                   and s.name not in self.skipped)


def plan(only=None, *, state: dict, version: str, york: Path | None, kodak: Path | None,
         steps: tuple[Step, ...] = STEPS, redo: bool = False, results: Path = ROOT / "results",
         cwd: Path = ROOT, source: str | None = None) -> Plan:
    """The steps to consider, needs first: all of them, or ``only`` and the steps they need.

    A done step whose outputs are missing is ``missing`` (it runs again), and so is one whose
    folders are missing where a step to run needs it; with ``redo`` the steps asked for (``only``,
    else all) are ``redo`` however they stand, and the steps they need run only where not done.
    """
    by_name = {s.name: s for s in steps}
    unknown = [n for n in (only or ()) if n not in by_name]
    if unknown:
        raise JdrInputError(f"--only: no step {', '.join(unknown)} (steps: {', '.join(by_name)})")
    wanted: list[str] = []

    def visit(name: str, trail=()):
        if name in trail:
            raise JdrInputError(f"release step {name} needs itself ({' -> '.join(trail + (name,))})")
        for need in by_name[name].needs:
            visit(need, trail + (name,))
        if name not in wanted:
            wanted.append(name)

    for name in (only or by_name):
        visit(name)
    from ._release_code import step_code

    order = [by_name[n] for n in wanted]
    source = source or _source()
    codes = {s.name: step_code(s.commands) for s in order}
    judged = {s.name: _judge(s, state, version, source, codes[s.name]) for s in order}
    status = {n: j[0] for n, j in judged.items()}
    reasons = {n: j[1] for n, j in judged.items() if j[1]}
    for s in order:
        if redo and (only is None or s.name in only):
            status[s.name] = "redo"
        elif status[s.name] in ("done", "changed") and not all((results / n).exists() for n in s.outputs):
            status[s.name] = "missing"
        anew = [n for n in s.needs if status.get(n) in ("stale", "todo", "redo")]
        in_place = [n for n in s.needs if status.get(n) == "changed"]
        if anew and status[s.name] in ("done", "changed"):  # what it read is made again from nothing first
            status[s.name], reasons[s.name] = "stale", f"needs {', '.join(anew)}, which runs again from nothing"
        elif in_place and status[s.name] == "done":  # ... or in place: its own rows stand, its tables are redone
            status[s.name], reasons[s.name] = "changed", f"needs {', '.join(in_place)}, which runs again in place"
    # a done step's folders (a dataset) count only where a step that is to run reads them: a clone
    # has no data/, and re-renders a dataset only for what needs it
    for s in reversed(order):
        if status[s.name] == "done" and not all((cwd / f).exists() for f in s.folders) and any(
                s.name in t.needs and status[t.name] != "done" for t in order):
            status[s.name] = "missing"
    estimate = {}
    for s in order:
        measured = state["steps"].get(s.name, {}).get("wall_s")
        whole = status[s.name] in ("done", "missing", "redo")  # a running step's wall time is partial
        estimate[s.name] = float(measured) if measured and whole else s.estimate_s
    skipped = {}
    for s in order:
        if s.york and not (york and york.is_dir()):
            skipped[s.name] = f"no York dataset at {york} (--york DIR)"
        elif s.kodak and not (kodak and kodak.is_dir()):
            skipped[s.name] = f"no Kodak24 images at {kodak} (--kodak DIR)"
        else:
            lacking = [n for n in s.needs if n in skipped]
            if lacking:
                skipped[s.name] = f"needs {', '.join(lacking)}"
    return Plan(order, status, estimate, skipped, reasons, codes)


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    if seconds < 120:
        return f"{seconds} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def format_plan(p: Plan) -> str:
    lines = [f"{'step':24s} {'status':8s} {'estimate':>9s}  outputs"]
    for s in p.order:
        status = "skip" if s.name in p.skipped else p.status[s.name]
        outputs = ", ".join(s.outputs + s.folders)
        why = p.skipped.get(s.name) or (p.reasons.get(s.name) if status not in ("done", "skip") else "")
        lines.append(f"{s.name:24s} {status:8s} {_duration(p.estimate[s.name]):>9s}  {outputs}"
                     + (f"  [{why}]" if why else ""))
    lines.append(f"left to run: {_duration(p.seconds_left())} (estimates for 2 cores; a done step's time is "
                 "its measured one)")
    return "\n".join(lines)


# --- running -------------------------------------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """The driver received SIGTERM (a scheduler, ``timeout``, a CI runner): stop as Ctrl-C does."""


#: Seconds a stopped command has to end after SIGINT (a bench finishes its row's bookkeeping) before SIGKILL.
STOP_GRACE_S = 20.0


def _run_command(command: str, cwd: Path) -> int:
    """Run one step command in a process group of its own; returns its exit status.

    An interruption of the driver (Ctrl-C, or SIGTERM through :class:`Terminated`) is passed on to the
    whole group, the command's own children included (a bench and its workers), as the SIGINT they
    handle; a group still running after :data:`STOP_GRACE_S` is killed. No command outlives the driver.
    """
    process = subprocess.Popen(["bash", "-c", command], cwd=cwd, env=_environment(), start_new_session=True)
    try:
        return process.wait()
    except BaseException:
        _stop_group(process)
        raise


def _stop_group(process: subprocess.Popen) -> None:
    """SIGINT to the command's process group; SIGKILL to what is left of it after :data:`STOP_GRACE_S`.

    The group is waited for, not only its leader: a shell's background jobs ignore SIGINT and outlive it.
    """
    import signal

    group = process.pid
    deadline = time.monotonic() + STOP_GRACE_S
    _signal_group(group, signal.SIGINT)
    while time.monotonic() < deadline and _group_alive(group, process):
        time.sleep(0.1)
    _signal_group(group, signal.SIGKILL)
    process.wait()


def _signal_group(group: int, sig) -> None:
    try:
        os.killpg(group, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _group_alive(group: int, leader: subprocess.Popen) -> bool:
    leader.poll()  # reap the leader once it has ended: a zombie still counts as a member
    try:
        os.killpg(group, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


def _environment() -> dict:
    env = dict(os.environ)
    bin_dir = str(Path(sys.executable).parent)
    env["PATH"] = bin_dir + os.pathsep + env.get("PATH", "")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _supersede(results: Path, step: Step, superseded: Path, cwd: Path, *, keep_benches: bool = False) -> list[str]:
    """Move the step's existing outputs (and folders) aside, never deleted: a step starts from nothing.

    ``keep_benches``: a step re-run in place keeps its bench CSVs and their ``.env.json`` where they are
    (their current rows stay; a copy goes aside) and moves the rest.
    """
    moved = []
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    for source, label in ([(results / n, n) for n in step.outputs] + [(cwd / f, f) for f in step.folders]):
        if source.exists():
            target = superseded / stamp / label
            target.parent.mkdir(parents=True, exist_ok=True)
            if keep_benches and _kept_in_place(source):
                shutil.copy2(source, target)
                continue
            shutil.move(str(source), str(target))
            moved.append(label)
    return moved


def _kept_in_place(path: Path) -> bool:
    """A bench CSV, or the ``.env.json`` of one: what a step re-run in place keeps (its rows stay current)."""
    if not path.is_file():
        return False
    if path.name.endswith(".env.json"):
        path = path.with_name(path.name.removesuffix(".env.json") + ".csv")
        if not path.is_file():
            return False
    return path.suffix == ".csv" and _is_bench_csv(path)


def _release_command(template: str, values: dict) -> str:
    """A step's command as the release runs it: the datasets filled in, ``--redo-changed`` for a bench.

    A bench re-run in place recomputes the rows whose method's code changed (it refuses them otherwise).
    """
    command = template.replace("{york}", values["york"]).replace("{kodak}", values["kodak"])
    if command.startswith("jdr bench ") and " --redo-changed" not in command:
        command += " --redo-changed"
    return command


def run(only=None, *, results: Path = ROOT / "results", york: Path | None = None, kodak: Path | None = None,
        superseded: Path = ROOT / "out" / "release-superseded", steps: tuple[Step, ...] = STEPS,
        cwd: Path = ROOT, dry_run: bool = False, redo: bool = False) -> int:
    """Run the plan (see the module docstring).

    0 when every step of it is done, 1 when some were skipped (each named on stderr), the failing
    command's status when one fails.

    Raises
    ------
    JdrInputError
        A step named in ``only`` that cannot run here (its external dataset is missing): nothing runs.
    """
    from jdr.environment import capture, environment_id

    version, revision = _version(), _revision()
    state = load_state(results)
    source = _source()  # once: the code a step is recorded with is the code the plan judged
    p = plan(only, state=state, version=version, york=york, kodak=kodak, steps=steps, redo=redo,
             results=results, cwd=cwd, source=source)
    print(f"jdr {version} at revision {revision}: release plan\n{format_plan(p)}", flush=True)
    asked = [n for n in (only or ()) if n in p.skipped]
    if asked and not dry_run:  # a step asked for by name that cannot run here is bad input, not a partial release
        raise JdrInputError(f"--only {asked[0]}: {p.skipped[asked[0]]}; nothing was run")
    if dry_run:
        return 0
    # before anything moves: a read-only results/ used to fail half-way through a move, a copy left behind
    check_output_dir(results)
    check_output_dir(superseded)
    env_id = environment_id(capture())
    values = {"york": str(york or ""), "kodak": str(kodak or "")}
    for step in p.order:
        if p.status[step.name] == "done" or step.name in p.skipped:
            continue
        record = state["steps"].get(step.name)
        status = p.status[step.name]
        if status != "running":
            moved = _supersede(results, step, superseded, cwd, keep_benches=status == "changed")
            if moved:
                print(f"[{step.name}] moved the previous {', '.join(moved)} to {superseded}", flush=True)
            if status == "changed":
                print(f"[{step.name}] runs in place: {p.reasons[step.name]}; its benches recompute only the rows "
                      "of those methods", flush=True)
            record = {"status": "running", "commands": [], "in_place": status == "changed"}
        record.update(version=version, git_rev=revision, env_id=env_id, source=source, status="running",
                      templates=list(step.commands), started=record.get("started") or _now(),
                      code=p.codes[step.name], needs={n: code_id(state["steps"].get(n)) for n in step.needs})
        state["steps"][step.name] = record
        _save_state(results, state)
        done = {c["command"]: c for c in record["commands"] if c.get("rc") == 0}
        for template in step.commands:
            command = _release_command(template, values)
            if command in done and not command.startswith("jdr bench") and not command.startswith("jdr render"):
                continue  # a finished command of a resumed step (bench and render resume themselves)
            print(f"[{step.name}] $ {command}", flush=True)
            start = time.perf_counter()
            rc = _run_command(command, cwd)
            wall = time.perf_counter() - start
            record["commands"] = [c for c in record["commands"] if c["command"] != command]
            record["commands"].append({"command": command, "rc": rc, "wall_s": round(wall, 1), "finished": _now()})
            record["wall_s"] = round(sum(c["wall_s"] for c in record["commands"]), 1)
            _save_state(results, state)
            if rc != 0:
                print(f"[{step.name}] failed (exit {rc}) after {_duration(wall)}; re-run to resume", file=sys.stderr)
                write_release_notes(results, state, steps=steps)
                return rc
        record.update(status="done", finished=_now(), files=output_records(results, step))
        _save_state(results, state)
        print(f"[{step.name}] done in {_duration(record['wall_s'])}", flush=True)
    write_release_notes(results, state, steps=steps)
    for name, reason in p.skipped.items():  # where a user (or a CI log) looks for what did not happen
        print(f"release: skipped {name}: {reason}", file=sys.stderr)
    return 1 if p.skipped else 0


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


# --- the check and the notes ---------------------------------------------------------------------------------

@dataclass
class FileCheck:
    name: str
    rows: int
    versions: list[str]
    revisions: list[str]
    problems: list[str]


def _is_bench_csv(path: Path) -> bool:
    with open(path, newline="") as handle:
        header = next(csv.reader(handle), [])
    return {"method", "params", "dataset_id"} <= set(header)


def output_records(results: Path, step: Step) -> dict[str, dict]:
    """What a finished step wrote: for each output file, its sha256, size and (a CSV's) row count.

    ``--check`` holds every file to it (:func:`recorded_problem`): an edited value, a cut or damaged file.
    """
    from jdr.files import sha256_file

    found = {}
    for name in step.outputs:
        path = results / name
        if path.is_file():
            found[name] = {"sha256": sha256_file(path), "bytes": path.stat().st_size}
            if path.suffix == ".csv":
                with open(path, "rb") as handle:
                    found[name]["rows"] = max(0, sum(1 for _ in handle) - 1)
    return found


def recorded_problem(results: Path, name: str, state: dict, steps: tuple[Step, ...]) -> str | None:
    """Why ``name`` is not the file its release step recorded, or None (it is, or no step writes it)."""
    from jdr.files import sha256_file

    owner = next((s for s in steps if name in s.outputs), None)
    record = state["steps"].get(owner.name) if owner else None
    if owner is None or not record or record.get("status") != "done":
        return None
    files = record.get("files")
    if not isinstance(files, dict) or name not in files:
        return (f"step {owner.name} recorded no digest of it (a RELEASE.json from before jdr 0.3): its values "
                "cannot be checked")
    want = files[name]
    if sha256_file(results / name) == want.get("sha256"):
        return None
    return (f"differs from the file step {owner.name} recorded ({want.get('rows', '?')} rows, sha256 "
            f"{str(want.get('sha256'))[:12]}...): edited or damaged since the release")


def check_results(results: Path, version: str, *, state: dict | None = None,
                  steps: tuple[Step, ...] = STEPS) -> list[FileCheck]:
    """Every CSV in ``results`` (recursively).

    Which versions and revisions made its rows, and what keeps it from being this release's (rows of other
    versions, stale rows, unstamped rows, code changed, a torn last row, and for a step's output any
    difference from the digest the step recorded in ``state``, :func:`recorded_problem`).
    """
    state = state if state is not None else load_state(results)
    # a file of a step that is done by its per-step code record is proven by that record: its rows may come from
    # an earlier version or revision whose code for them is this one's
    proven = {name for s in steps if isinstance(state["steps"].get(s.name, {}).get("code"), dict)
              and step_status(s, state, version) == "done" for name in s.outputs}
    checks = []
    for path in sorted(results.rglob("*.csv")):
        name = str(path.relative_to(results))
        problems = []
        recorded = recorded_problem(results, name, state, steps)
        if recorded:
            problems.append(recorded)
        try:
            bench = _is_bench_csv(path)
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            checks.append(FileCheck(name, 0, [], [], [f"unreadable, not a UTF-8 CSV ({type(exc).__name__})"]))
            continue
        if bench:
            from ._results import inspect_results
            from .leaderboard import load_results

            try:
                if inspect_results(path).tail == "torn":
                    problems.append("its last row is cut off (a torn file)")
                table = load_results([path])
            except JdrInputError as exc:
                checks.append(FileCheck(name, 0, [], [], problems + [str(exc)]))
                continue
            versions = sorted(set(table["jdr_version"].astype(str)))
            revisions = sorted(set(table["git_rev"].astype(str)))
            stale = int((table["stale"] != "").sum())
            if stale:
                problems.append(f"{stale} stale rows")
            rows = len(table)
        else:
            with open(path, newline="") as handle:
                records = list(csv.DictReader(handle))
            rows = len(records)
            if records and "jdr_version" not in records[0]:
                checks.append(FileCheck(name, rows, [], [], ["no jdr_version column (not made by a release)"]))
                continue
            versions = sorted({r["jdr_version"] for r in records})
            revisions = sorted({r.get("git_rev", "") for r in records})
        if not rows:
            problems.append("no rows: nothing to vouch for")
        others = [v for v in versions if v != version]
        if others and name not in proven:
            problems.append(f"rows of jdr {', '.join(others)}")
        for rev in revisions:
            if rev.endswith("+dirty"):
                problems.append(f"rows from uncommitted code ({rev})")
                continue
            if name in proven:
                continue
            changed = code_changed(rev)
            if changed is None:  # git cannot compare: no such revision here, or none recorded
                problems.append(f"revision {rev or '(none)'} cannot be checked here (not in this repository)")
            elif changed:
                problems.append(f"code changed since {rev}")
        checks.append(FileCheck(name, rows, versions, revisions, problems))
    return checks


def _machine() -> str:
    try:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        memory = float("nan")
    return (f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs, {memory:.0f} GiB, "
            f"Python {platform.python_version()}")


def write_release_notes(results: Path, state: dict | None = None, *, steps: tuple[Step, ...] = STEPS) -> Path:
    """``results/RELEASE.md`` from the state and the check of every CSV; returns its path."""
    version = _version()
    state = state if state is not None else load_state(results)
    checks = check_results(results, version, state=state, steps=steps)
    by_step = {s.name: s for s in steps}
    source = _source()
    envs = sorted({r.get("env_id", "") for r in state["steps"].values()} - {""})
    revs = sorted({r.get("git_rev", "") for r in state["steps"].values()} - {""})
    current = [c for c in checks if not c.problems]
    lines = [f"# Release jdr {version}", "",
             f"Written by `python -m benchmark.release` (`make results`) on {_now()}, at revision {_revision()}, "
             f"on {_machine()}.", "",
             f"- Steps run at revisions: {', '.join(revs) or 'none yet'}; environments: {', '.join(envs) or 'none'} "
             "(spelled out in each CSV's `.env.json`).",
             f"- **{len(current)} of {len(checks)} CSV files in `results/` come from this release** "
             f"(none stale, and every row made by jdr {version} with no code change since the revisions that made "
             "them, or by a step whose record shows the code its commands run is this release's: its rows may be "
             "older than the version).",
             "", "## Steps", "",
             "| step | status | version | revision | wall time | outputs |", "|---|---|---|---|---|---|"]
    for step in steps:
        record = state["steps"].get(step.name, {})
        status = step_status(step, state, version, source)
        lines.append(f"| {step.name} | {status} | {record.get('version', '')} | {record.get('git_rev', '')} | "
                     f"{_duration(record['wall_s']) if record.get('wall_s') else ''} | "
                     f"{', '.join(step.outputs + step.folders)} |")
    lines += ["", "## Commands", ""]
    for name, record in state["steps"].items():
        if name not in by_step:
            continue
        lines += [f"### {name}", "", "```sh"]
        lines += [f"{c['command']}   # {c['wall_s']:.0f} s, exit {c['rc']}, {c['finished']}"
                  for c in record.get("commands", [])]
        lines += ["```", ""]
    lines += ["## Check of every CSV", "", "| file | rows | versions | revisions | verdict |", "|---|---|---|---|---|"]
    for c in checks:
        verdict = "this release" if not c.problems else "; ".join(c.problems)
        lines.append(f"| {c.name} | {c.rows} | {', '.join(c.versions)} | {', '.join(c.revisions)} | {verdict} |")
    path = results / NOTES
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    """The command line: parse ``argv`` and run; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m benchmark.release", description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated steps (and the data steps they need); default: all")
    parser.add_argument("--redo", action="store_true",
                        help="run the steps asked for again from nothing, even where done (the steps they "
                             "need only where not done)")
    parser.add_argument("--plan", action="store_true", help="print the plan and the time estimate, run nothing")
    parser.add_argument("--check", action="store_true",
                        help="check every CSV in results/ against this release, write RELEASE.md, run nothing")
    parser.add_argument("--york", default="../shared/york", help="the York dataset (default: ../shared/york)")
    parser.add_argument("--kodak", default="../shared/kodak24", help="the Kodak24 images (default: ../shared/kodak24)")
    parser.add_argument("--results", default=str(ROOT / "results"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    results = Path(args.results)
    import signal

    def terminated(*_):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, terminated)
    only = None if args.only is None else [n.strip() for n in args.only.split(",") if n.strip()]
    try:
        if only is not None and not only:  # "--only ," or "--only ''" named no step: it must not mean all of them
            raise JdrInputError(f"--only {args.only!r} names no step (steps: {', '.join(s.name for s in STEPS)})")
        if args.check:
            path = write_release_notes(results)
            bad = [c for c in check_results(results, _version()) if c.problems]
            for c in bad:
                print(f"{c.name}: {'; '.join(c.problems)}")
            print(f"wrote {path}: {len(bad)} CSV file(s) not from this release")
            return 1 if bad else 0
        return run(only, results=results, york=Path(args.york), kodak=Path(args.kodak), dry_run=args.plan,
                   redo=args.redo, steps=STEPS)
    except JdrInputError as exc:
        print(f"release: error: {exc}", file=sys.stderr)
        return 2
    except Terminated:
        print("release: stopped by SIGTERM; the running command was stopped and the step stays 'running': re-run "
              "to resume", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("release: interrupted; re-run to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
