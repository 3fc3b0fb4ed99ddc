"""SDP backends behind one interface, and the registry of what can run here.

``get(name)`` returns the backend class; ``get(name).setup(form, **options)`` builds its
solver data once; ``.solve(x)`` re-solves for a state. ``available()`` lists the names whose
solver imports (and, for MOSEK, is licensed) on this machine. A name like ``"clarabel+cvxopt"``
is a chain (:mod:`sdmpc.backends.chain`): the next member is tried when one gives no certified
answer.
"""
from __future__ import annotations

import importlib

from .base import Backend, BackendUnavailable

__all__ = ["Backend", "BackendUnavailable", "get", "available", "names", "reason"]

# name -> (module, class). Each backend's solver code lives in its own module.
_REGISTRY = {
    "clarabel": ("clarabel_", "ClarabelBackend"),
    "cvxopt": ("cvxopt_", "CvxoptBackend"),
    "scs": ("scs_", "ScsBackend"),
    "sdpa": ("sdpa_", "SdpaBackend"),
    "cvxpy": ("cvxpy_", "CvxpyBackend"),
    "mosek": ("mosek_", "MosekBackend"),
    "ipm": ("ipm_", "IpmBackend"),
}


def names() -> list:
    """Every backend sdmpc knows, available here or not."""
    return list(_REGISTRY)


def _load(name: str):
    mod, cls = _REGISTRY[name]
    return getattr(importlib.import_module(f"{__name__}.{mod}"), cls)


def reason(name: str) -> str | None:
    """Why ``name`` cannot run here (None if it can)."""
    if "+" in name:
        why = [f"{m}: {reason(m)}" for m in name.split("+") if reason(m) is not None]
        return "; ".join(why) or None
    if name not in _REGISTRY:
        return f"unknown backend (known: {names()})"
    try:
        return _load(name).unavailable_reason()
    except Exception as exc:  # a backend module that fails to import is unavailable, not fatal
        return f"backend module failed to import: {exc}"


def available() -> list:
    """Names of the backends usable on this machine."""
    return [n for n in _REGISTRY if reason(n) is None]


def get(name: str) -> type:
    """The backend class for ``name``; raises BackendUnavailable with the reason otherwise."""
    if not isinstance(name, str):
        raise BackendUnavailable(repr(name), "backend names are strings", available())
    key = name.lower()
    why = reason(key)
    if why is not None:
        raise BackendUnavailable(name, why, available())
    if "+" in key:
        from .chain import chain_class

        return chain_class(key.split("+"))
    return _load(key)
