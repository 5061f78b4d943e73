"""The ``graspjax`` command line (:func:`main`): one module per group of commands."""

from graspjax.cli.app import main

__all__ = ["main"]
