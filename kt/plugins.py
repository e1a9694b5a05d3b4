"""Classes of one's own, named by import path in a config: a domain map (``transfer.map_class``)
or an inverse model (``explorer.model_class``). Importing one and making its keyword arguments."""

from __future__ import annotations

import copy
import functools
import importlib
import inspect


def import_class(path: str, methods: tuple[str, ...], what: str) -> type:
    """The class at ``path`` (``package.module.Class``), which must have ``methods`` (given as
    calls, ``"fit(z_source, z_target)"``); ValueError in one sentence naming what is wrong
    otherwise. ``what`` says what the class is for ("the map class", "the inverse model class")."""
    module_name, _, class_name = str(path).rpartition(".")
    if not module_name or not class_name:
        raise ValueError(f"{path!r} is not an import path of a class (give package.module.Class, "
                         f"the module on PYTHONPATH)")
    try:
        found = getattr(importlib.import_module(module_name), class_name)
    except ImportError as error:
        raise ValueError(f"cannot import {module_name} for {what} {path} ({error}; is the "
                         f"folder holding it on PYTHONPATH?)") from None
    except AttributeError:
        raise ValueError(f"module {module_name} has no {class_name}") from None
    names = [method.partition("(")[0] for method in methods]
    if not isinstance(found, type) or not all(callable(getattr(found, m, None)) for m in names):
        calls = " and ".join(methods)
        raise ValueError(f"{path} is not a class with {calls} (give its import path, "
                         f"package.module.Class)")
    return found


def class_arguments(cls: type, params: dict, **offered) -> dict:
    """A class's keyword arguments: ``params``, plus each of ``offered`` (``motor_dims``,
    ``random_state``, ...) that its constructor's signature names and ``params`` does not set."""
    arguments = copy.deepcopy(dict(params))  # a constructor that changes a list changes no setting
    try:
        accepted = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        return arguments
    for name, value in offered.items():
        if name in accepted and name not in arguments:
            arguments[name] = value
    return arguments


def accepts(method, name: str) -> bool:
    """Whether ``method``'s signature names the parameter ``name``."""
    try:
        return name in inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False


def failure(error: BaseException) -> str:
    """``"ValueError at mymodels.py:12: message"``: an exception of a class of one's own, with
    the innermost line of its traceback outside installed packages and kt (the user's code),
    else the innermost line."""
    import os
    import sys
    import traceback

    frames = traceback.extract_tb(error.__traceback__)
    kt_folder = os.path.dirname(os.path.abspath(__file__))
    libraries = {os.path.abspath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    own = [f for f in frames if not os.path.abspath(f.filename).startswith(tuple(libraries))
           and not os.path.abspath(f.filename).startswith(kt_folder + os.sep)]
    frame = (own or frames or [None])[-1]
    where = f" at {os.path.basename(frame.filename)}:{frame.lineno}" if frame else ""
    return f"{type(error).__name__}{where}: {error}"


@functools.lru_cache(maxsize=None)
def module_digest(path: str) -> str | None:
    """The first 16 hex digits of the sha256 of the source file that defines the class at
    ``path`` (its own module, also when a package re-exports it); None if there is none to read.
    results.json records it: editing the class does not change the config hash, and a rerun that
    skips says the code changed. Taken once per process, when a run first asks (its jobs run the
    code imported then, even if the file is edited meanwhile)."""
    import hashlib

    module_name, _, class_name = str(path).rpartition(".")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
        with open(inspect.getsourcefile(cls), "rb") as handle:
            return hashlib.sha256(handle.read()).hexdigest()[:16]
    except (ImportError, AttributeError, TypeError, OSError, ValueError):
        return None
