"""θ YAML: exact round trip, every rejection names file and field, and the shipped default is valid."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from asv_sampling.core.features import FeatureLayout
from asv_sampling.core.policy import Policy, ThetaError, default_theta_path, load_theta, save_theta


def _saved(tmp_path, **overrides):
    pol = Policy(FeatureLayout("multires", 2, contrast=True), "heading3", "rotation_shared")
    pol.theta = np.random.default_rng(0).normal(size=pol.n_parameters) / 3.0
    path = tmp_path / "theta.yaml"
    save_theta(pol, path, {"command": "train_policy --out theta.yaml", "seed": 3})
    if overrides:
        doc = yaml.safe_load(path.read_text())
        for k, v in overrides.items():
            if v is _DELETE:
                del doc[k]
            else:
                doc[k] = v
        path.write_text(yaml.safe_dump(doc))
    return pol, path


_DELETE = object()


def test_round_trip_is_exact(tmp_path):
    pol, path = _saved(tmp_path)
    back = load_theta(path)
    assert back.layout == pol.layout and back.action_set == "heading3"
    assert back.parametrization == "rotation_shared"
    assert np.array_equal(back.theta, pol.theta)
    assert back.metadata["seed"] == 3 and back.metadata["command"].startswith("train_policy")


@pytest.mark.parametrize(
    "overrides,field",
    [
        ({"theta": [0.5, 1.0]}, "theta"),  # wrong length
        ({"theta": [float("nan")] * 50}, "theta"),
        ({"theta": "abc"}, "theta"),
        ({"layout": {"kind": "daisy", "levels": 2}}, "layout"),
        ({"layout": {"kind": "multires", "levels": 0}}, "layout"),
        ({"layout": "multires"}, "layout"),
        ({"format_version": 99}, "format_version"),
        ({"action_set": "eight"}, "action_set"),
        ({"parametrization": "tied"}, "parametrization"),
        ({"n_features": 7}, "n_features"),
        ({"kind": "something/else"}, "kind"),
        ({"training": [1, 2]}, "training"),
        ({"theta": _DELETE}, "theta"),
        ({"layout": _DELETE}, "layout"),
        ({"format_version": _DELETE}, "format_version"),
        ({"action_set": _DELETE}, "action_set"),
        ({"parametrization": _DELETE}, "parametrization"),
    ],
)
def test_every_rejection_names_file_and_field(tmp_path, overrides, field):
    _, path = _saved(tmp_path, **overrides)
    with pytest.raises(ThetaError) as exc:
        load_theta(path)
    msg = str(exc.value)
    assert str(path) in msg and f"'{field}'" in msg, msg


def test_unreadable_or_non_mapping_files(tmp_path):
    with pytest.raises(ThetaError, match="cannot read"):
        load_theta(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("theta: [1, 2\n")
    with pytest.raises(ThetaError, match="not valid YAML"):
        load_theta(bad)
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ThetaError, match="mapping"):
        load_theta(bad)


def test_shipped_default_theta_is_valid_and_from_train_policy():
    path = default_theta_path()
    assert path.name == "theta_default.yaml" and path.exists()
    pol = load_theta()
    assert pol.n_parameters == pol.theta.size and np.abs(pol.theta).max() > 0
    meta = pol.metadata
    assert meta["command"].startswith("train_policy ")
    for key in ("seed", "iterations", "fields", "config"):
        assert key in meta
    cfg = meta["config"]
    assert cfg["parametrization"] == pol.parametrization and cfg["action_set"] == pol.action_set
    assert FeatureLayout(cfg["layout_kind"], cfg["levels"], cfg["contrast"]) == pol.layout
