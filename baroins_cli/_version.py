"""The package version, in a module of its own: modules inside the package import it from
here, not from the package (whose __init__ lazily imports the API, which imports them)."""
__version__ = "0.1.0"
