"""The scene reference and its JSON Schema are what the dataclasses generate, and the schema accepts
every shipped scene and refuses what the parser refuses."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from zfwarp.config.parse import read_toml, shipped_dir
from zfwarp.scene_docs import DOCS, reference, schema


def test_the_committed_reference_and_schema_are_generated():
    assert (DOCS / "scenes.md").read_text() == reference() + "\n", "run python -m zfwarp.scene_docs --write"
    assert json.loads((DOCS / "scene.schema.json").read_text()) == schema()


@pytest.mark.parametrize("scene", sorted(p.name for p in shipped_dir().glob("*.toml")))
def test_every_shipped_scene_fits_the_schema(scene):
    jsonschema.validate(read_toml(shipped_dir() / scene), schema())


def test_the_schema_refuses_an_unknown_key_a_wrong_type_and_a_value_out_of_range():
    good = read_toml(Path(shipped_dir()) / "zebrafish_small.toml")
    for bad in ({**good, "gird": {}}, {**good, "grid": {**good["grid"], "h_cm": "small"}},
                {**good, "grid": {**good["grid"], "h_cm": -1.0}}, {**good, "precision": "float16"},
                {**good, "grid": {**good["grid"], "cells": [20, 20]}}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema())
