"""Property test (issue 17): any mutation of a shipped config exits 0 or 2 -- never 1, never a traceback.

Hypothesis mutates the resolved YAML of every shipped ``tune_configs`` file
(every domain): a leaf set to a wrong type, a huge or tiny number, NaN or
infinity, a garbage string or nested garbage; a key deleted (required ones
too); an unknown key added; a whole section replaced. It also adds ``--set``
overrides with such values (written as YAML text, sometimes not valid YAML).
Each input goes through ``coopmarl validate`` in this process (everything
``train``/``tune`` check before Ray starts: the sections, every grid point
built by the domain's builder, metric names, loggers), and must end with exit
0 or 2, no traceback on stderr, at most one strict JSON object on stdout, well
within a time bound per example.

Integers are drawn small (-3..40) or astronomically large, not in between: a
mid-sized valid layout (a warehouse of 100 aisles) is a legitimate but slow
config, not a bad input.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import time
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rllib_ext.cli import main
from rllib_ext.experiment import load_yaml

REPO = Path(__file__).resolve().parents[1]
#: Shipped configs that are cheap to validate (the thesis-sized warehouse builds a 1,372-node layout).
CONFIGS = sorted(p for p in (REPO / "tune_configs").glob("*/*.yaml") if "thesis" not in p.name)
#: Examples per run; ``COOPMARL_FUZZ_EXAMPLES=5000`` explores further (randomly) than CI's fixed 250.
EXAMPLES = int(os.environ.get("COOPMARL_FUZZ_EXAMPLES", "250"))
#: Seconds one validation may take. The slowest shipped sweep validates in about 0.5 s here; a
#: mutation that drops the warehouse's layout fields and changes its speed builds the thesis
#: layout's path tables afresh (about 10 s on a busy 2-core machine): valid, just slow.
PER_EXAMPLE_S = 30.0

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-3, 40),
    st.sampled_from([10**6, 2**31, 2**63, 10**30, -(10**30)]),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e308, -1e-320, 0.0]),
    st.text(max_size=12),
    st.sampled_from(
        [
            "",
            "a2c",
            "ppo",
            "star",
            "file",
            "../../x",
            "/etc/passwd",
            "env_runners/episode_return_mean",
            "1e-3",
            "true",
            "null",
        ]
    ),
)
garbage = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=8,
)


def paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a nested mapping (mappings and leaves)."""
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            out.append((*prefix, key))
            out += paths(value, (*prefix, key))
    return out


def mutate(raw: dict, op: str, path: tuple, value: Any, new_key: str) -> None:
    parent = raw
    for key in path[:-1]:
        parent = parent[key]
    last = path[-1]
    if op == "set":
        parent[last] = value
    elif op == "delete":
        del parent[last]
    elif op == "add" and isinstance(parent[last], dict):
        parent[last][new_key] = value
    elif op == "add":
        parent[new_key] = value


@st.composite
def configs(draw):
    source = draw(st.sampled_from(CONFIGS))
    raw = load_yaml(source)
    for _ in range(draw(st.integers(1, 3))):
        options = paths(raw)
        if not options:
            break
        mutate(
            raw,
            draw(st.sampled_from(["set", "set", "delete", "add"])),
            draw(st.sampled_from(options)),
            draw(garbage),
            draw(st.text(min_size=1, max_size=10)),
        )
    overrides = []
    for _ in range(draw(st.integers(0, 2))):
        key = draw(
            st.one_of(
                st.sampled_from([".".join(map(str, p)) for p in paths(load_yaml(source))] or ["env"]),
                st.text(max_size=15),
            )
        )
        value = draw(
            st.one_of(garbage.map(lambda v: yaml.safe_dump(v, default_flow_style=True).strip()), st.text(max_size=15))
        )
        overrides += ["--set", f"{key}={value}"]
    return source, raw, overrides


def run_validate(path: Path, sweep: bool, overrides: list[str]) -> tuple[int, str, str, float]:
    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["validate", str(path), "--json", *(["--sweep"] if sweep else []), *overrides])
    return rc, out.getvalue(), err.getvalue(), time.perf_counter() - start


def strict(text: str) -> Any:
    def refuse(constant):
        raise ValueError(f"bare {constant}")

    return json.loads(text, parse_constant=refuse)


def test_every_mutated_config_exits_0_or_2_without_a_traceback(tmp_path):
    # warm up: RLlib's imports and each domain's first build (the thesis layouts too, which a deleted
    # env.config falls back to) are not the fuzz's cost
    for source in sorted((REPO / "tune_configs").glob("*/*.yaml")):
        raw = load_yaml(source)
        rc, _, err, _ = run_validate(source, "tune" in raw, [])
        assert rc in (0, 2), err
    seen: dict[int, int] = {}
    times: list[float] = []

    @settings(
        max_examples=EXAMPLES,
        deadline=None,  # timed below: a deadline miss that a cache hides on replay
        # would be reported as flaky
        derandomize="COOPMARL_FUZZ_EXAMPLES" not in os.environ,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(configs())
    def check(case):
        source, raw, overrides = case
        path = tmp_path / f"{source.parent.name}-{source.name}"
        try:
            path.write_text(yaml.safe_dump(raw, allow_unicode=False))
        except yaml.YAMLError:
            return
        sweep = isinstance(raw, dict) and "tune" in raw
        rc, out, err, seconds = run_validate(path, sweep, overrides)
        seen[rc] = seen.get(rc, 0) + 1
        assert rc in (0, 2), f"exit {rc} for {source.name} {overrides}: {err[-2000:]}"
        assert "Traceback" not in err, err[-3000:]
        assert seconds < PER_EXAMPLE_S
        lines = [line for line in out.splitlines() if line.strip()]
        assert len(lines) <= 1
        if lines:
            assert rc == 0 and strict(lines[0])["valid"] is True
        if rc == 2:
            assert err.startswith("coopmarl validate: error: "), err
        times.append(seconds)

    start = time.perf_counter()
    check()
    elapsed = time.perf_counter() - start
    print(f"{len(times)} examples in {elapsed:.1f}s; slowest validation {max(times):.2f}s; outcomes {seen}")
    assert elapsed < 90 * EXAMPLES / 250
    # the mutations hit both outcomes. Exit 0 is rare (3 to 8 of the 250 in runs of 2026-12-20) and the
    # examples are not fixed by derandomize alone: Hypothesis 6.17x mixes string constants harvested from
    # every loaded module into st.text(), so which test files ran before this one, or a string added
    # anywhere in the code, changes a few examples (5 of 250 between this file alone and after 9 others).
    # "> 5" failed that way; at least one exit 0 is what the check means.
    assert seen.get(2, 0) > 50 and seen.get(0, 0) >= 1, seen


def test_the_fuzz_sees_every_domain():
    names = {load_yaml(p)["env"]["name"] for p in CONFIGS}
    assert names == {"maintenance", "warehouse", "binpack", "referential", "carousel"}
