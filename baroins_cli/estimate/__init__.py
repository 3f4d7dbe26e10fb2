"""Estimation: the parameter table, the filter engine, and the identification of the noise
model from the log itself.

=================  ==========================================================================
module             holds
=================  ==========================================================================
``params``         the parameter table (one row per identified quantity), ``NoiseParams``,
                   ``ParamEstimate``, ``Calibration``
``layout``         the state vector of a model (from core/models.py's table)
``engine``         the filter engine: one Kalman pass per run (packed inputs), the fault
                   policy, the RTS smoother, the innovation likelihood
``epochs``         from aligned arrays to the engine's runs: INS increments, gaps, subsets
``derivatives``    numerical derivatives, many likelihood points at once (``pmap``)
``search``         starting points, L-BFGS-B climbs, Newton steps
``intervals``      curvature, profile-likelihood and bound-reach intervals
``identify``       the search, the intervals and each row's rules: ``identify``
``steps``          what a plan does after the search, each step a new Calibration
``plans``          fuse's and fit's identification plans
``fuse``           one log's fuse computation (``fuse_inputs``, ``FuseSettings``)
``feedback``       the models on the paper's feedback formulation (``loop3``)
``statespace``     ``fit --method mle``: the state-space fit (``fit_state_space``)
=================  ==========================================================================

Nothing here reads the config, aligns, reads files or writes reports: pipeline/ builds the
settings (pipeline/settings.py) and hands them down.  Importing this package is cheap (the
CLI's config imports the parameter table).
"""
