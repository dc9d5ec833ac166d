"""The merge rule of configuration files, for every section of every configuration type.

A key a file does not give keeps its default, at every level: a section given
in part (``[grip]`` with only ``kp``) is merged onto *that scenario's* default
section (a walk's spring grip stays a spring), never rebuilt from the
section class's own defaults (which made a partial ``[grip]`` turn a walk's
spring grip rigid, and a partial ``[control]`` reset a walk's gains K to
2 and a spatial walk's axis to a planar one).
"""

from __future__ import annotations

import dataclasses
import typing

import pytest
from test_robot import toml_value  # the suite's one TOML writer

from reactionless.config import ControlConfig, GripConfig, from_mapping
from reactionless.crawl import CrawlConfig, load_crawl_config
from reactionless.errors import ConfigError
from reactionless.experiment import ExperimentConfig, load_experiment_config
from reactionless.gait import WalkConfig, load_walk_config
from reactionless.spatial_experiment import SpatialExperimentConfig, load_spatial_experiment_config
from reactionless.spatial_walk import SpatialWalkConfig, load_spatial_walk_config

SCENARIOS = {
    "walk": (WalkConfig, load_walk_config),
    "spatial-walk": (SpatialWalkConfig, load_spatial_walk_config),
    "experiment": (ExperimentConfig, load_experiment_config),
    "spatial-experiment": (SpatialExperimentConfig, load_spatial_experiment_config),
    "crawl": (CrawlConfig, load_crawl_config),
}
STRINGS = {"controller": ("paper", "dls"), "model": ("rigid", "spring"), "engine": ("fast", "reference"),
           "sensing": ("motor", "link"), "solver": ("daqp", "proxqp"), "profile": ("linear", "min-jerk")}
REFUSED = {("spatial-experiment", "grip", "model"): "a spatial robot's gripper is held rigidly",
           ("spatial-walk", "trajectory", "preview"): "the swing preview is for planar walks only",
           ("crawl", "trajectory", "preview"): "the swing preview is for planar walks only",
           ("crawl", "control", "controller"): "a crawl runs no-rns or qp",
           ("crawl", "control", "axis"): "a crawl holds no reactionless axis",
           ("crawl", "control", "hold_axis"): "a crawl holds no reactionless axis",
           ("crawl", "grip", "model"): "a crawl's grips are spring-dampers"}


def _other(kind: str, section: str, name: str, default, hint):
    """A valid value of the field that differs from its default."""
    if name == "axis":
        return "moment" if kind in ("walk", "experiment") else "t1"
    if name in STRINGS:
        a, b = STRINGS[name]
        return b if default == a else a
    if hint is bool or hint == (bool | None):
        return not default
    if name == "substeps":  # an integer or none
        return 3
    if name == "gravity":  # a vector (names resolve to vectors: tests/test_gravity.py)
        return (0.0, -1e-4, 0.0)
    if isinstance(default, tuple):
        return tuple(0.5 * x for x in default) if name == "gains" else (7.0,)
    if default is None or default == 0:
        return 0.5
    return 0.5 * default


def _cases():
    for kind, (cls, _) in SCENARIOS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(hints[f.name]):
                sec_hints = typing.get_type_hints(hints[f.name])
                for g in dataclasses.fields(hints[f.name]):
                    yield pytest.param(kind, f.name, g.name, sec_hints[g.name], id=f"{kind}-{f.name}.{g.name}")


@pytest.mark.parametrize("kind, section, name, hint", list(_cases()))
def test_one_field_of_a_section_keeps_every_other_at_the_scenarios_default(tmp_path, kind, section, name, hint):
    cls, load = SCENARIOS[kind]
    default = cls()
    value = _other(kind, section, name, getattr(getattr(default, section), name), hint)
    path = tmp_path / "one.toml"
    path.write_text(f"[{section}]\n{name} = {toml_value(value)}\n", encoding="utf-8")
    if (kind, section, name) in REFUSED:
        with pytest.raises(ConfigError, match=REFUSED[(kind, section, name)]):
            load(path)
        return
    loaded = load(path)
    expected = dataclasses.replace(default, **{section: dataclasses.replace(getattr(default, section), **{name: value})})
    assert getattr(getattr(loaded, section), name) == value
    assert loaded == expected  # every other field of the section, every other section, every top-level field


@pytest.mark.parametrize("kind", sorted(SCENARIOS))
def test_a_file_without_sections_keeps_every_section(tmp_path, kind):
    cls, load = SCENARIOS[kind]
    path = tmp_path / "top.toml"
    path.write_text("control_time = 4.0\nmeasure_time = 5.0\n" if "experiment" in kind else "cycles = 3\n")
    loaded, default = load(path), cls()
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(getattr(default, f.name)):
            assert getattr(loaded, f.name) == getattr(default, f.name), f.name


def test_the_walks_partial_grip_stays_a_spring(tmp_path):
    """The case of issue 11: ``[grip] kp = ...`` in a walk's file kept the walk's spring model."""
    path = tmp_path / "grip.toml"
    path.write_text("[grip]\nkp = 1000.0\n")
    grip = load_walk_config(path).grip
    assert grip == dataclasses.replace(WalkConfig().grip, kp=1000.0) and grip.model == "spring"


def test_from_mapping_merges_onto_a_base():
    """``base``: an instance to update; its sections are the defaults of partial sections."""
    base = WalkConfig(stride=0.03, control=ControlConfig(axis="normal", gains=(5.0, 5.0, 5.0)))
    cfg = from_mapping(WalkConfig, {"cycles": 2, "control": {"controller": "dls"}}, "x", base=base)
    assert cfg == dataclasses.replace(base, cycles=2, control=dataclasses.replace(base.control, controller="dls"))
    assert from_mapping(GripConfig, {"kp": 1.0}, "grip") == GripConfig(kp=1.0)  # no base: the class's defaults
    with pytest.raises(ConfigError, match=r"^x\.control\.gains\[0\]: expected a number"):
        from_mapping(WalkConfig, {"control": {"gains": ["a", 1, 1]}}, "x")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_a_setting_is_never_nan_or_infinite(tmp_path, value):
    """TOML can write nan and inf; no setting takes them (they crashed runs deep inside)."""
    path = tmp_path / "nan.toml"
    path.write_text(f"support_tangent_deg = {value}\n")
    with pytest.raises(ConfigError, match=rf"support_tangent_deg: expected a finite number, got {value}"):
        load_experiment_config(path)
    path.write_text(f"[grip]\ntangential_limit = {value}\n")
    with pytest.raises(ConfigError, match="grip.tangential_limit"):
        load_walk_config(path)
