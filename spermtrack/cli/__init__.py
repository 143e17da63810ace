"""``spermtrack`` command line: a thin layer over the Python API.

Every module in this package that is not private registers its subcommand(s) on
:data:`app` when imported; this file imports them all, so adding a command is adding
a module.
"""
from __future__ import annotations

import importlib
import pkgutil

from ._app import app, main

for _mod in sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")):
    importlib.import_module(f"{__name__}.{_mod}")

__all__ = ["app", "main"]
