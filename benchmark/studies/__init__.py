"""The studies behind the figures in ``results/``.

Each module is one measurement, run as ``python -m benchmark.studies.NAME`` with the command (and the ``results/``
file it writes) in its docstring; ``results/README.md`` gives each run's command and figures.

- ``calibration_accuracy``: calibrated against exact map, per corner rule and board set;
  predicted uncertainty beside (``results/calibration_accuracy*.csv``, ``calibration_uncertainty*.csv``);
- ``kodak24``: the learned methods against their papers (``results/kodak24.csv``);
- ``noise_estimation``: the Poisson-Gaussian estimators on rendered raw mosaics (``results/noise_estimation.csv``);
- ``prior_ablation``: richer graph priors for the joint solver against ``bm3d`` (``results/prior_ablation.csv``);
- ``render_noise``: render noise and geometry of the generator's settings (printed; quoted in ``results/README.md``);
- ``render_speed``: render seconds per scene, ``--fast`` and its levers (``results/render_speed.csv``, ``render_levers.csv``);
- ``scaling``: wall time against workers and size (``results/scaling.csv``);
- ``speed_joint``: speed and memory of the joint solver (printed; quoted in the joint solver's guide);
- ``speed_learned``: speed and memory of the learned methods and the jointness specs (``results/speed_learned.csv``,
  ``speed_jointness.csv``);
- ``tune``, ``tune_bm3d``, ``tune_learned``: parameter choices on York's tuning frames 0006 / 0010 only;
- ``twin_resampling``: what rendering through a resampled master costs (``results/twin_resampling*.csv``).

The harness they use (``benchmark.bench``, ``leaderboard``, ``report``, ``jointness``) is one level up.
"""
