"""The package's version (``pyproject.toml`` reads it from here).

In a module of its own so that modules the package's ``__init__`` imports, such as
:mod:`avoidopt.pyomo_solver`, can read it without importing the ``__init__`` back.
"""

__version__ = "0.1.0"
