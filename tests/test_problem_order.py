"""Validation problems come in the document's order, not pydantic's.

Pydantic 2.13 lists a JSON object's unknown keys before its fields' errors, 2.14 after
them, and Python-mode validation after them too; problems_from_validation sorts by where
each JSON path is written, so these tests fail under either version if pydantic's order
shows through.
"""

from __future__ import annotations

import json
from typing import Literal

import pytest
from pydantic import BaseModel, ConfigDict, ValidationError

from palm_framework.errors import problems_from_validation
from palm_framework.plugins import strict_validate


class Item(BaseModel):
    model_config = ConfigDict(extra="forbid")

    size: int
    name: str = "x"


class Doc(BaseModel):
    model_config = ConfigDict(extra="forbid")

    layout: Literal["small", "classic"]
    count: int
    items: list[Item] = []


#: Unknown keys before and after wrong-typed values, at the top and inside a list, and
#: missing fields (not written: before the keys written in their object, in field order).
DATA = {
    "colour": 1,
    "layout": "clasic",
    "items": [{"size": "2", "shape": 1}, {"nme": "a"}],
}

IN_DOCUMENT_ORDER = [
    ("count", "missing required field 'count'"),
    ("colour", "unknown field 'colour'; allowed: layout, count, items"),
    ("layout", "Input should be 'small' or 'classic'"),
    ("items[0].size", "expected an integer, got the string '2'"),
    ("items[0].shape", "unknown field 'shape'; allowed: size, name"),
    ("items[1].size", "missing required field 'size'"),
    ("items[1].nme", "unknown field 'nme'; did you mean 'name'?"),
]


def _problems(data: object, json_mode: bool) -> list[tuple[str, str]]:
    with pytest.raises(ValidationError) as caught:
        if json_mode:
            strict_validate(Doc, data)
        else:
            Doc.model_validate(data, strict=True)
    found = problems_from_validation(caught.value, "f.json", data=data, model=Doc)
    return [(p.path, p.message) for p in found]


@pytest.mark.parametrize("json_mode", [True, False], ids=["json", "python"])
def test_problems_follow_the_document_not_pydantic(json_mode: bool) -> None:
    assert _problems(DATA, json_mode) == IN_DOCUMENT_ORDER


def test_the_same_keys_written_in_another_order_are_reported_in_that_order() -> None:
    data = {"items": [{"shape": 1, "size": "2"}], "layout": "clasic", "colour": 1}
    assert _problems(data, json_mode=True) == [
        ("count", "missing required field 'count'"),
        ("items[0].shape", "unknown field 'shape'; allowed: size, name"),
        ("items[0].size", "expected an integer, got the string '2'"),
        ("layout", "Input should be 'small' or 'classic'"),
        ("colour", "unknown field 'colour'; allowed: layout, count, items"),
    ]


def test_without_the_data_problems_are_in_json_path_order() -> None:
    with pytest.raises(ValidationError) as caught:
        Doc.model_validate_json(json.dumps(DATA), strict=True)
    found = problems_from_validation(caught.value, "f.json")
    assert [p.path for p in found] == [
        "colour",
        "count",
        "items[0].shape",
        "items[0].size",
        "items[1].nme",
        "items[1].size",
        "layout",
    ]
