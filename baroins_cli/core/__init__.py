"""Numerical core: arrays and dataclasses in, dataclasses out.  No I/O, no click, no matplotlib."""
