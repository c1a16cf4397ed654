"""``NAME=W,NAME=W`` text -> ``{name: weight}``: the one parser of named weights (the training scenes' mix,
the simulator's kind weights); the callers check the names."""

from __future__ import annotations

import math


def parse_weights(text: str) -> dict[str, float]:
    """``{"a": 0.5, "b": 2.0}`` from ``"a=0.5, b=2"``; ``ValueError`` with a one-line reason on a part that
    is not ``NAME=W`` with W a finite number >= 0, or on a name given twice.  Empty parts are skipped; whether
    the names are known, or the weights all zero, is the caller's to check.

    >>> parse_weights("random=0.5, static-2=0.5")
    {'random': 0.5, 'static-2': 0.5}
    """
    out: dict[str, float] = {}
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        name, sep, value = part.partition("=")
        name = name.strip()
        try:
            w = float(value) if sep else math.nan
        except ValueError:
            w = math.nan
        if not sep or not name or not (w >= 0 and math.isfinite(w)):
            raise ValueError(f"expected NAME=W,... with W a number >= 0; got {part!r}")
        if name in out:
            raise ValueError(f"{name} is named twice")
        out[name] = w
    return out
