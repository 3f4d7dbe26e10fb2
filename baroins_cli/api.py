"""Python API for notebooks and scripts; the CLI is a thin layer over these."""
from __future__ import annotations


def fuse(*args, **kwargs):
    """Run the baro-inertial filter; see :func:`baroins_cli.fuse_pipeline.fuse`."""
    from .fuse_pipeline import fuse as _fuse
    return _fuse(*args, **kwargs)


def fit(*args, **kwargs):
    """Fit the baro error model; see :func:`baroins_cli.fit_pipeline.fit`."""
    from .fit_pipeline import fit as _fit
    return _fit(*args, **kwargs)
