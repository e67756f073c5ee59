"""Package surface: star import, sorted __all__, version, exception family, parameter table."""

from __future__ import annotations

import dataclasses

import pytest

import raven_wbc
from raven_wbc.robots.raven.params import RavenParams, parameter_table


def test_star_import():
    namespace: dict = {}
    exec("from raven_wbc import *", namespace)
    for name in raven_wbc.__all__:
        assert name in namespace, name


def test_all_is_sorted_unique_and_resolves():
    names = raven_wbc.__all__
    assert names == sorted(names)
    assert len(set(names)) == len(names)
    for name in names:
        assert getattr(raven_wbc, name) is not None


def test_version():
    assert isinstance(raven_wbc.__version__, str)
    parts = raven_wbc.__version__.split(".")
    assert len(parts) >= 2 and all(p.isdigit() for p in parts[:2])


def test_exceptions_share_one_root():
    errors = [getattr(raven_wbc, n) for n in raven_wbc.__all__ if n.endswith("Error")]
    assert len(errors) >= 9
    for err in errors:
        assert issubclass(err, raven_wbc.RavenError), err
    assert issubclass(raven_wbc.FrameNotFoundError, raven_wbc.UnknownNameError)
    assert issubclass(raven_wbc.InfeasibleStackError, raven_wbc.QPError)
    assert issubclass(raven_wbc.StateError, ValueError)
    assert issubclass(raven_wbc.UnknownNameError, KeyError)


def test_exception_messages_carry_context():
    err = raven_wbc.UnknownNameError("back-end", "gurobi", ["proxqp", "daqp"])
    assert str(err) == "unknown back-end 'gurobi'; valid back-ends: daqp, proxqp"
    assert err.valid == ["daqp", "proxqp"]
    assert str(raven_wbc.StateError("q", "bad")) == "q: bad"
    assert str(raven_wbc.ConfigError("no key", source="a.toml")) == "a.toml: no key"
    assert str(raven_wbc.QPError("not solved", level="pitch")) == "level 'pitch': not solved"
    assert raven_wbc.DynamicsError("x", residual=1e-3).residual == 1e-3


@pytest.mark.parametrize(
    "kind, listed",
    [
        ("infeasibility policy", "valid infeasibility policies"),
        ("foot", "valid feet"),
        ("reference phase (phase_stacks)", "valid reference phases (phase_stacks)"),
        ("phase of foot 'footprint' (4 points)", "valid phases of foot 'footprint' (4 points)"),
        ("axis", "valid axes"),
        ("scenario", "valid scenarios"),
    ],
)
def test_unknown_names_list_the_valid_ones_in_the_plural(kind, listed):
    assert f"{listed}: a, b" in str(raven_wbc.UnknownNameError(kind, "x", ["b", "a"]))


def test_every_parameter_is_declared_paper_or_assumption():
    rows = parameter_table()
    assert rows
    for row in rows:
        assert row.origin in {"paper", "assumption"}, f"{row.name}: origin {row.origin!r}"
        assert row.note.strip(), f"{row.name}: empty note"
    origins = {row.origin for row in rows}
    assert origins == {"paper", "assumption"}


def test_every_params_dataclass_field_has_metadata():
    """Field by field, on the dataclasses themselves (not only through parameter_table)."""
    params = RavenParams()
    for group in dataclasses.fields(params):
        obj = getattr(params, group.name)
        assert dataclasses.is_dataclass(obj)
        for f in dataclasses.fields(obj):
            assert f.metadata.get("origin") in {"paper", "assumption"}, f"{group.name}.{f.name}"
            assert str(f.metadata.get("note", "")).strip(), f"{group.name}.{f.name}"


@pytest.mark.parametrize(
    "name",
    [
        "compute_terms",
        "contact_constraints",
        "constrained_dynamics",
        "impact_map",
        "legged_robot",
    ],
)
def test_public_functions_are_documented(name):
    assert (getattr(raven_wbc, name).__doc__ or "").strip()
