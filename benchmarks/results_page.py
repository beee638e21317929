"""The generated part of a results page: the text between two markers, rewritten from raw data.

Used by the ``report [--check]`` commands of the benchmark scripts (``python benchmarks/X.py`` puts
this directory on ``sys.path``).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path


def rewrite_between(doc: Path, begin: str, end: str, body: str, check: bool, hint: str) -> int:
    """Put ``body`` between ``begin`` and ``end`` in ``doc``; with ``check``, only compare (exit status 1 and
    ``hint`` on stderr when the page disagrees). Returns the exit status; SystemExit when ``doc`` lacks either
    marker (the body would otherwise land at the end of the page)."""
    text = doc.read_text()
    if begin not in text or end not in text:
        raise SystemExit(f"{doc}: no {begin} ... {end} block")
    head, _, rest = text.partition(begin)
    _, _, tail = rest.partition(end)
    new = f"{head}{begin}\n{body}{end}{tail}"
    if check:
        if new != text:
            print(f"{doc} disagrees with its raw data: {hint}", file=sys.stderr)
            return 1
        return 0
    doc.write_text(new)
    return 0


def seed_stats(values: list[float]) -> tuple[float, float, float]:
    """Mean, std (population, as the thesis's "std over seeds") and 95 % CI half-width (Student t; nan for
    one value) of per-seed values."""
    from rllib_ext.plots import t975

    n = len(values)
    mu = sum(values) / n
    std = math.sqrt(sum((v - mu) ** 2 for v in values) / n)
    sample_sd = math.sqrt(sum((v - mu) ** 2 for v in values) / (n - 1)) if n > 1 else float("nan")
    return mu, std, t975(n - 1) * sample_sd / math.sqrt(n) if n > 1 else float("nan")


def emit(results: dict, out: str | None) -> None:
    """Stamp ``results["load_at_end"]``, print them as JSON and, with ``out``, write them there (raw data)."""
    results["load_at_end"] = os.getloadavg()[0]
    text = json.dumps(results, indent=1)
    print(text)
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text + "\n")
