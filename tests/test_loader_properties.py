"""Property: any TOML document given to the model-file or design-file loader either loads or
raises the toolbox's own error (an :class:`~aris_ctrl.errors.ArisError` naming the file) —
never a bare ``TypeError``, ``KeyError``, ``IndexError`` or traceback.

The documents are the shipped files mutated by hypothesis: values replaced by values of any
TOML type (strings, booleans, integers of any size, floats including nan and ±inf, dates and
date-times, arrays, tables), keys and tables deleted or added, and the text itself cut and
spliced (invalid TOML)."""

from __future__ import annotations

import datetime as dt
import json
import math
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aris_ctrl.errors import ArisError

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "aris_nominal.toml"
DESIGN = REPO / "designs" / "hinf_default.toml"
SETTINGS = settings(max_examples=25, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


# --------------------------------------------------------------------------- TOML out
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dt.datetime | dt.date | dt.time):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dumps(doc: dict) -> str:
    """A TOML document (top-level keys, every table inline) for ``doc``."""
    return "".join(f"{json.dumps(k)} = {_value(v)}\n" for k, v in doc.items())


# --------------------------------------------------------------------------- strategies
_keys = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1,
                max_size=8)
_scalars = st.one_of(
    st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(), st.text(max_size=12),
    st.datetimes(min_value=dt.datetime(1, 1, 1)), st.dates(), st.sampled_from(
        ["low", "moderate", "hinf", "lqr", "ft", "m", "kg", "iss", "tustin", ""]),
    st.floats(-1e3, 1e3))
_values = st.recursive(_scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=6), st.dictionaries(_keys, kids, max_size=3)), max_leaves=12)


def _mutate(data, doc):
    """Apply 1–3 random mutations to ``doc`` in place (a parsed TOML document)."""
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        node = doc
        while True:  # walk down to a random container
            kids = list(node.keys()) if isinstance(node, dict) else list(range(len(node)))
            inner = [k for k in kids if isinstance(node[k], dict | list) and node[k]]
            if not inner or data.draw(st.booleans(), label="stop"):
                break
            node = node[data.draw(st.sampled_from(inner), label="into")]
        kids = list(node.keys()) if isinstance(node, dict) else list(range(len(node)))
        op = data.draw(st.sampled_from(["replace", "delete", "add"] if kids else ["add"]),
                       label="op")
        if op == "add":
            value = data.draw(_values, label="new value")
            if isinstance(node, dict):
                node[data.draw(_keys, label="new key")] = value
            else:
                node.append(value)
        else:
            k = data.draw(st.sampled_from(kids), label="at")
            if op == "delete":
                del node[k]
            else:
                node[k] = data.draw(_values, label="value")


def _check(load, path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            load(path)
        except ArisError as exc:
            # the file, or (design files) the model file it names when that file is at fault
            assert str(path) in str(exc) or str(MODEL) in str(exc), \
                f"the message does not name the file: {exc}"


# --------------------------------------------------------------------------- the loaders
def _load_model(path):
    from aris_ctrl.model.reader import load_model

    return load_model(path)


def _load_design(path):
    from aris_ctrl.design.spec import design_model, load_design

    return design_model(load_design(path))  # the model it names, too


def _base(path: Path) -> dict:
    import tomllib

    doc = tomllib.loads(path.read_text())
    if path == DESIGN:
        doc["design"]["model"] = str(MODEL)  # the copy lives elsewhere
    return doc


@pytest.mark.parametrize("which", ["model", "design"])
@SETTINGS
@given(data=st.data())
def test_any_mutated_document_loads_or_raises_the_toolbox_error(tmp_path, which, data):
    src, load = (MODEL, _load_model) if which == "model" else (DESIGN, _load_design)
    doc = _base(src)
    _mutate(data, doc)
    path = tmp_path / f"mutated_{which}.toml"
    path.write_text(dumps(doc))
    _check(load, path)


@pytest.mark.parametrize("which", ["model", "design"])
@settings(max_examples=25, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.tuples(st.floats(0, 1), st.floats(0, 0.02)),
       splice=st.text(max_size=30))
def test_any_spliced_text_loads_or_raises_the_toolbox_error(tmp_path, which, cut, splice):
    src, load = (MODEL, _load_model) if which == "model" else (DESIGN, _load_design)
    text = dumps(_base(src))
    i = int(cut[0] * len(text))
    j = min(len(text), i + int(cut[1] * len(text)))
    path = tmp_path / f"spliced_{which}.toml"
    path.write_bytes((text[:i] + splice + text[j:]).encode("utf-8", "surrogatepass"))
    _check(load, path)


def test_the_serializer_round_trips_the_shipped_files(tmp_path):
    import tomllib

    for src in (MODEL, DESIGN):
        doc = _base(src)
        assert tomllib.loads(dumps(doc)) == doc
