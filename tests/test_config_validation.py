"""Validation where the value enters: every leaf of the `PipelineConfig` tree is checked by
its own frozen dataclass's ``__post_init__``, so a flag, a config file and a method variant
are held to the same rule.

Two properties over every leaf (walked with `dataclasses.fields`, recursively):

- drawn across its domain and edges (hypothesis: negative, zero, NaN, inf, huge, wrong-length
  tuples, unknown strings), a value put into the tree with `dataclasses.replace` either
  validates or fails with one `InputError` line that names the field, never another
  exception;
- no silent acceptance of nonsense: NaN and -inf are refused everywhere, +inf everywhere but
  where it means "no limit" (`INF_MEANS_NO_LIMIT`), a negative value wherever the field is a
  length, a time, a count, a mass, a force or a probability (everything but `SIGNED`), a
  probability or share above 1 (`FRACTIONS`), a tuple of the wrong length or with a NaN.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contacthandover.config import PipelineConfig
from contacthandover.errors import InputError

BASE = PipelineConfig()


@dataclasses.dataclass(frozen=True)
class Leaf:
    """One leaf of the tree: its dotted ``path``, the dataclass that owns it, its type hint
    and default value."""

    path: tuple[str, ...]
    owner: type
    hint: Any
    default: Any

    @property
    def name(self) -> str:
        return self.path[-1]

    @property
    def dotted(self) -> str:
        return ".".join(self.path)


def _leaves(node: Any, prefix: tuple[str, ...] = ()) -> list[Leaf]:
    hints = get_type_hints(type(node))
    out: list[Leaf] = []
    for f in dataclasses.fields(node):
        value = getattr(node, f.name)
        if dataclasses.is_dataclass(value):
            out += _leaves(value, (*prefix, f.name))
        else:
            out.append(Leaf((*prefix, f.name), type(node), hints[f.name], value))
    return out


def _unique(leaves: list[Leaf]) -> list[Leaf]:
    """One leaf per (owner class, field): a class used at several places (the IK settings)
    is drawn once, at its first place."""
    seen: set[tuple[type, str]] = set()
    out = []
    for leaf in leaves:
        if (leaf.owner, leaf.name) not in seen:
            seen.add((leaf.owner, leaf.name))
            out.append(leaf)
    return out


ALL_LEAVES = _leaves(BASE)
LEAVES = _unique(ALL_LEAVES)


def with_value(root: Any, path: tuple[str, ...], value: Any) -> Any:
    """``root`` with the leaf at ``path`` set to ``value``, each dataclass on the way
    rebuilt with `dataclasses.replace` (so every ``__post_init__`` on the path runs)."""
    if len(path) == 1:
        return dataclasses.replace(root, **{path[0]: value})
    child = with_value(getattr(root, path[0]), path[1:], value)
    return dataclasses.replace(root, **{path[0]: child})


# ------------------------------------------------------------------------ strategies

EDGE_FLOATS = (0.0, -0.0, 1e-12, -1e-12, 0.5, 1.0, -1.0, 1.5, 90.0, 180.0, 1e9, -1e9, 1e300)
EDGE_FLOATS += (math.nan, math.inf, -math.inf, 5e-324)
EDGE_INTS = (0, 1, 2, -1, -2, 3, 7, 16, 64, 10**6, 2**31, -(2**31), 2**63, 10**18)


def _floats_near(default: Any) -> st.SearchStrategy:
    edges = st.sampled_from(EDGE_FLOATS)
    wide = st.floats(allow_nan=True, allow_infinity=True)
    if isinstance(default, (int, float)) and not isinstance(default, bool) and default:
        scaled = st.floats(-3.0, 3.0).map(lambda k: float(default) * k)
        return st.one_of(edges, wide, scaled)
    return st.one_of(edges, wide)


def _ints_near(default: Any) -> st.SearchStrategy:
    edges = st.sampled_from(EDGE_INTS)
    near = st.integers(-3, 3).map(lambda d: int(default or 0) + d)
    return st.one_of(edges, near, st.integers(-(10**12), 10**12))


def strategy_for(hint: Any, default: Any = None) -> st.SearchStrategy:
    """Values of type ``hint`` across its domain and edges, around ``default``."""
    origin = get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        arms = [a for a in get_args(hint) if a is not type(None)]
        return st.one_of(st.none(), *(strategy_for(a, default) for a in arms))
    if origin is Literal:
        choices = get_args(hint)
        return st.one_of(st.sampled_from(choices), st.text(max_size=12), st.just(""))
    if origin is tuple:
        args = get_args(hint)
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else args[0]
        item_default = default[0] if default else None
        items = strategy_for(inner, item_default)
        drawn = st.lists(items, min_size=0, max_size=5).map(tuple)
        if default is not None:  # the default with one item changed
            tweaked = st.tuples(st.integers(0, max(len(default) - 1, 0)), items).map(
                lambda iv: tuple(iv[1] if i == iv[0] else v for i, v in enumerate(default))
            )
            return st.one_of(drawn, tweaked)
        return drawn
    if hint is bool:
        return st.booleans()
    if hint is int:
        return _ints_near(default)
    if hint is float:
        return _floats_near(default)
    if hint is str:
        return st.one_of(st.just(default), st.text(max_size=12), st.just(""))
    if hint is Path:
        return st.none()  # paths are checked where the folder is read
    raise AssertionError(f"no strategy for {hint!r}")


def _check_outcome(leaf: Leaf, value: Any) -> Any:
    """Build the tree with ``value`` at ``leaf``: the config, or None after an `InputError`
    that is one line naming the field (any other exception fails the test)."""
    try:
        return with_value(BASE, leaf.path, value)
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text and text.strip(), f"{leaf.dotted}={value!r}: {text!r}"
        assert leaf.name in text, f"{leaf.dotted}={value!r}: error does not name it: {text!r}"
        return None


# ------------------------------------------------------------------------ properties


def test_every_default_and_every_method_validates():
    from contacthandover import methods

    assert len(LEAVES) > 150  # the walk reaches every stage
    for leaf in ALL_LEAVES:
        assert with_value(BASE, leaf.path, leaf.default) == BASE, leaf.dotted
    for name in methods.names():
        methods.method_config(name, BASE)
    from contacthandover.human_model import RECEIVER_PRESETS

    assert RECEIVER_PRESETS  # every preset is a validated ReceiverConfig


@pytest.mark.parametrize("leaf", LEAVES, ids=[leaf.dotted for leaf in LEAVES])
@settings(
    max_examples=20,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_a_drawn_value_validates_or_is_one_input_error_line(leaf, data):
    value = data.draw(strategy_for(leaf.hint, leaf.default), label=leaf.dotted)
    _check_outcome(leaf, value)


# Where +inf is a meaning, not a mistake
INF_MEANS_NO_LIMIT = {"rerank.ray_max_m"}
# Fields whose negative values mean something (angles that go both ways: the receiver's
# place, a facing cosine, the arm's joint angles, shoulder extension included)
SIGNED = {
    "world.receiver.bearing_deg",
    "world.receiver.facing_deg",
    "receiver_plan.view.min_facing_cos",
    "take.search.min_forearm_cos",
    "take.search.min_closure",  # a closure quality is a cosine: -1 (none) .. 1
    "position.arm.shoulder_range_deg",
    "position.arm.elbow_range_deg",
    "position.arm.shoulder_mid_deg",
    "position.arm.elbow_mid_deg",
    "grasp.table_margin_m",  # below 0: the gripper boxes may sink that far into the table
}
# Probabilities, weights and shares: at most 1
FRACTIONS = {
    "contacts.threshold",
    "cluster.threshold",
    "grasp_filter.min_score",
    "rerank.lam",
    "position.alpha",
    "position.arm.com_upper_arm",
    "position.arm.com_forearm",
    "position.arm.com_hand",
    "receiver_plan.grasp.weight_score",
    "receiver_plan.view.min_facing_cos",
    "take.search.min_forearm_cos",
    "take.search.min_closure",
    "motion.planning.edge_resolution",
    "world.decomposition.threshold",
    "cloud.discontinuity_ratio",
    "world.receiver.hand_length_ratio",
}


def _refused(leaf: Leaf, value: Any) -> bool:
    return _check_outcome(leaf, value) is None


def _numbers(hint: Any) -> set[type]:
    arms = get_args(hint) if get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    return {a for a in arms if a in (int, float)}


def _nonsense_numbers(leaf: Leaf) -> list[Any]:
    kinds = _numbers(leaf.hint)
    bad: list[Any] = []
    if float in kinds:
        bad += [math.nan, -math.inf]
        if leaf.dotted not in INF_MEANS_NO_LIMIT:
            bad.append(math.inf)
        if leaf.dotted not in SIGNED:
            bad += [-1.0, -1e-9]
        if leaf.dotted in FRACTIONS:
            bad += [1.5, 1.0 + 1e-9]
    if int in kinds:
        bad += [-1, -(2**40)]
    return bad


NUMBER_LEAVES = [leaf for leaf in LEAVES if _numbers(leaf.hint)]


def _assert_refused_all(leaf: Leaf, accepted: list[Any]) -> None:
    assert not accepted, f"{leaf.dotted} accepts {accepted}"


@pytest.mark.parametrize("leaf", NUMBER_LEAVES, ids=[leaf.dotted for leaf in NUMBER_LEAVES])
def test_no_silent_nonsense_numbers(leaf):
    _assert_refused_all(leaf, [v for v in _nonsense_numbers(leaf) if not _refused(leaf, v)])


TUPLE_LEAVES = [leaf for leaf in LEAVES if get_origin(leaf.hint) is tuple]
# Lists where () is a meaning: no fallback pre-grasp back-offs, no intermediate decimations
EMPTY_MEANS_NONE = {
    "grasp.pregrasp_fallback_backoffs_m",
    "world.decomposition.more_faces",  # () : from the first decimation straight to the mesh
}


@pytest.mark.parametrize("leaf", TUPLE_LEAVES, ids=[leaf.dotted for leaf in TUPLE_LEAVES])
def test_no_silent_nonsense_tuples(leaf):
    d = leaf.default
    args = get_args(leaf.hint)
    fixed = not (len(args) == 2 and args[1] is Ellipsis)
    empty = None if leaf.dotted in EMPTY_MEANS_NONE else ()
    bad: list[Any] = [empty, (*d, d[-1]) if fixed else None, d[:-1] if fixed else None]
    if all(isinstance(v, (int, float)) for v in d):
        bad += [(math.nan, *d[1:]), (-1, *d[1:])] if leaf.dotted not in SIGNED else []
    else:  # nested tuples: an inner one emptied or given a NaN
        bad += [((), *d[1:]), ((math.nan, *d[0][1:]), *d[1:])]
    _assert_refused_all(leaf, [v for v in bad if v is not None and not _refused(leaf, v)])


CHOICE_LEAVES = [
    leaf for leaf in ALL_LEAVES if get_origin(leaf.hint) is Literal or leaf.hint is str
]
FREE_TEXT = {"world.receiver.preset"}  # recorded, never read (ReceiverConfig's docstring)


@pytest.mark.parametrize("leaf", CHOICE_LEAVES, ids=[leaf.dotted for leaf in CHOICE_LEAVES])
def test_unknown_choices_are_refused(leaf):
    if leaf.dotted in FREE_TEXT:
        assert not _refused(leaf, "anything")
        return
    for bad in ("", "nonsense", leaf.default.upper() + "x"):
        assert _refused(leaf, bad), f"{leaf.dotted} accepts {bad!r}"


def test_a_stage_of_the_wrong_type_is_one_input_error():
    with pytest.raises(InputError, match="PipelineConfig.tsdf must be a TsdfConfig") as info:
        dataclasses.replace(BASE, tsdf=3)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "dotted,value",
    [("tsdf.resolution", 0), ("cluster.eps_m", "nan"), ("world.timestep_s", -1.0)],
)
def test_a_config_file_is_held_to_the_same_rule(dotted, value):
    """config.json goes through the same ``__post_init__`` as a flag or a method variant."""
    from contacthandover.config import config_from_json, config_to_json

    tree = config_to_json(BASE)
    *parents, name = dotted.split(".")
    node = tree
    for p in parents:
        node = node[p]
    node[name] = value
    with pytest.raises(InputError, match=name) as info:
        config_from_json(tree)
    assert "\n" not in str(info.value)
