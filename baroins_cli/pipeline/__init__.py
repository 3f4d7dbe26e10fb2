"""The orchestration of ``fuse`` and ``fit``, and nothing else.

- :mod:`.fuse`: read, align, ``estimate.fuse.fuse_inputs``, ``report.fuse_summary.build_summary``,
  ``report.fuse_report.write_outputs`` (``fuse``, ``run_fuse``, ``FuseRun``).
- :mod:`.fit`: read, align, the ACF or state-space fit, the config and JSON it writes
  (``fit``, ``run_fit``).

The numerics live in ``core/``, the summaries and text in ``report/``.
"""
