"""The shipped YAML files (config/) hold the defaults of the dataclasses that read them.

A key whose value differs from its dataclass default must be listed in REASONS with the
reason, or the default is changed: otherwise tests that build ``LabelerConfig()`` test a
variant nobody runs (the C++ structs have the same check: ssma_sim's test_config.cpp).
"""

import dataclasses
import pathlib
import sys

import pytest
import yaml

from ssma_learning.commands import CsvConfig, ProtocolConfig
from ssma_learning.features import SimFeatureConfig
from ssma_learning.labeling import LabelerConfig
from ssma_sim.driver import DriverConfig, DriverNodeConfig

CONFIG = pathlib.Path(__file__).resolve().parents[3] / "config"

#: (file, section or None for the whole file, dataclasses that read it)
READERS = [
    ("driver.yaml", None, (DriverConfig, DriverNodeConfig)),
    ("learning.yaml", "labeler", (LabelerConfig,)),
    ("learning.yaml", "sim_features", (SimFeatureConfig,)),
    ("learning.yaml", "csv", (CsvConfig,)),
    ("learning.yaml", "protocol", (ProtocolConfig,)),
]

#: "file:section/key" -> why the shipped value is not the default.
REASONS: dict[str, str] = {}


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) or isinstance(b, float):
        return a == pytest.approx(b, rel=1e-12, abs=0.0)
    return a == b


def _defaults(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def disagreements() -> list[str]:
    out = []
    for file, section, classes in READERS:
        data = yaml.safe_load((CONFIG / file).read_text()) or {}
        values = data.get(section) if section else data
        assert isinstance(values, dict), f"{file}: no section {section!r}"
        known = {}
        for cls in classes:
            known.update(_defaults(cls))
        for key, value in values.items():
            name = f"{file}:{section + '/' if section else ''}{key}"
            if key in known and not _same(value, known[key]) and name not in REASONS:
                out.append(f"{name}: the YAML says {value!r}, the default is {known[key]!r}")
    return out


def test_shipped_yaml_agrees_with_the_dataclass_defaults():
    assert disagreements() == [], "change the defaults, or give the reason in REASONS"


def test_the_check_sees_a_disagreement(tmp_path, monkeypatch):
    # The same check on a copy of driver.yaml with one value changed names that key.
    for name in ("driver.yaml", "learning.yaml"):
        (tmp_path / name).write_text((CONFIG / name).read_text())
    text = (tmp_path / "driver.yaml").read_text()
    assert "recovery_timeout: 12.0" in text
    (tmp_path / "driver.yaml").write_text(text.replace("recovery_timeout: 12.0", "recovery_timeout: 25.0"))
    monkeypatch.setattr(sys.modules[__name__], "CONFIG", tmp_path)
    assert disagreements() == ["driver.yaml:recovery_timeout: the YAML says 25.0, the default is 12.0"]
