"""Imported once by the batch forkserver so forked workers start with the heavy modules
loaded.  Any failure is ignored here: the worker then imports (and reports) it itself."""
import importlib

MODULES = ("numpy", "pandas", "scipy.linalg", "scipy.stats", "baroins_cli.config",
           "baroins_cli.io", "baroins_cli.align", "baroins_cli.fuse_pipeline",
           "baroins_cli.fit_pipeline", "baroins_cli.batch.runner")

for _m in MODULES:
    try:
        importlib.import_module(_m)
    except BaseException:  # noqa: BLE001 - a broken optional import must not kill the server
        pass
