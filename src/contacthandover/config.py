"""The one pipeline config: every stage's frozen settings in one tree, and its JSON form.

`PipelineConfig` gathers the frozen config dataclass of every stage (each defined next to
its stage). The CLI is generated from it (``--pipeline.position.alpha 0.7``), a method is a
variant of it (`contacthandover.methods`), and every run folder records it as
``config.json`` (`config_to_json`, read back with `config_from_json`).

JSON form: nested objects in field order; tuples as lists; paths as strings; non-finite
floats as the strings ``"inf"``, ``"-inf"``, ``"nan"`` (so the file stays strict JSON).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from contacthandover.contacts.config import ContactsConfig
from contacthandover.delivery.orientation import OrientationConfig
from contacthandover.delivery.position import PositionConfig
from contacthandover.delivery.receiver_plan import ReceiverPlanConfig
from contacthandover.errors import InputError
from contacthandover.grasping.cluster import ClusterConfig
from contacthandover.grasping.config import ContactGraspNetConfig
from contacthandover.grasping.rerank import RerankConfig
from contacthandover.metrics import VisibilityConfig
from contacthandover.metrics.take import TakeSearchConfig
from contacthandover.perception.pointcloud import CloudConfig
from contacthandover.perception.tsdf import TsdfConfig
from contacthandover.sim.config import (
    CaptureSetup,
    GraspExecutionConfig,
    MotionConfig,
    TakeConfig,
    WorldConfig,
)

CONFIG_JSON_VERSION = 1


@dataclass(frozen=True)
class GraspFilterConfig:
    """Contact-GraspNet candidates kept for re-ranking: confidence ``S >= min_score``, with
    their contact point on the object (the segment filter of its inference)."""

    min_score: float = 0.23

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_score <= 1.0:
            raise InputError(
                f"grasp_filter min_score {self.min_score} is not a confidence in [0, 1]"
            )


# when the take's squeezed finger targets are commanded (`TakeReadingConfig.squeeze_at`)
SQUEEZE_AT = ("close", "release")


@dataclass(frozen=True)
class TakeReadingConfig:
    """The take reading (`contacthandover.pipeline.take_step`): a receiver hand takes the
    delivered object. ``enabled``; ``search``: the kinematic hand-pose search over every
    participant map (`metrics.take`; the hand model comes scaled to the receiver by the
    simulator's rule, so the search's own rescaling is off); ``physics``: the take with
    physics (`sim.take`); ``extra_participants``: besides the median participant's best pose,
    this many more participants (the next nearest the median) are taken with physics, and
    the take is held only when every one holds; ``squeeze``: the executed fingers' targets
    lie this share of their synergy's range beyond the angles where they met the object
    (`metrics.take.squeezed_angles`), so that the force limit presses; ``squeeze_at``: when
    those targets are commanded: ``close`` (default) as the fingers close, while the robot
    still holds the object, or ``release``: the fingers close to the contact angles and
    squeeze when the robot starts to let go, as a receiver's grip force rises while the
    giver's falls (docs/take.md, "Why held objects fall"); ``way_ins``: how many
    hand poses of a participant are tried when the physics take's own check finds the way
    in blocked before any physics step (``approach_collides``; each next one the search's
    best with the blocked ones excluded, `pipeline.take_step`): a receiver does not push
    the hand into the robot when another grasp of the same contacts is open; 1 (default):
    the first pose only."""

    enabled: bool = True
    search: TakeSearchConfig = field(
        default_factory=lambda: TakeSearchConfig(scale_to_receiver=False)
    )
    physics: TakeConfig = field(default_factory=TakeConfig)
    extra_participants: int = 0
    squeeze: float = 0.0
    squeeze_at: str = "close"
    way_ins: int = 1  # more: docs/take.md, "Another way in" (measured, off)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise InputError(f"take.enabled must be true or false, got {self.enabled!r}")
        if isinstance(self.extra_participants, bool) or not 0 <= self.extra_participants <= 49:
            raise InputError(
                f"take.extra_participants must be an integer in 0..49, got "
                f"{self.extra_participants!r}"
            )
        if isinstance(self.way_ins, bool) or not isinstance(self.way_ins, int) or self.way_ins < 1:
            raise InputError(f"take.way_ins must be an integer >= 1, got {self.way_ins!r}")
        sq = self.squeeze
        if isinstance(sq, bool) or not isinstance(sq, (int, float)) or not 0.0 <= sq <= 1.0:
            raise InputError(f"take.squeeze must be a share in [0, 1], got {sq!r}")
        if self.squeeze_at not in SQUEEZE_AT:
            raise InputError(
                f"take.squeeze_at must be one of {', '.join(SQUEEZE_AT)}, got {self.squeeze_at!r}"
            )


@dataclass(frozen=True)
class PipelineConfig:
    """Every stage's settings, in the order the data flows; the CLI shows them all.

    world (scene, receiver, physics), capture (the 16 views), tsdf (fusion), cloud (head
    camera cloud), contacts (contact model, threshold, ground-truth maps), cluster (DBSCAN),
    grasp_net (Contact-GraspNet inference), grasp_filter, rerank (C = λ S − (1 − λ) O and
    what to rank by), grasp (execution in the simulator), motion (base and arm motion),
    position (handover point), orientation (object orientation and its mode), receiver_plan
    (the receiver-first scorer, constraints and delivery-aware grasp choice), visibility
    (metric tolerances), take (the receiver hand's take reading), save_pictures; robot: the
    robot that hands over (a name of `contacthandover.robot.robots`).
    """

    world: WorldConfig = field(default_factory=WorldConfig)
    capture: CaptureSetup = field(default_factory=CaptureSetup)
    tsdf: TsdfConfig = field(default_factory=TsdfConfig)
    cloud: CloudConfig = field(default_factory=CloudConfig)
    contacts: ContactsConfig = field(default_factory=ContactsConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    grasp_net: ContactGraspNetConfig = field(default_factory=ContactGraspNetConfig)
    grasp_filter: GraspFilterConfig = field(default_factory=GraspFilterConfig)
    rerank: RerankConfig = field(default_factory=RerankConfig)
    grasp: GraspExecutionConfig = field(default_factory=GraspExecutionConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    position: PositionConfig = field(default_factory=PositionConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    receiver_plan: ReceiverPlanConfig = field(default_factory=ReceiverPlanConfig)
    visibility: VisibilityConfig = field(default_factory=VisibilityConfig)
    take: TakeReadingConfig = field(default_factory=TakeReadingConfig)
    save_pictures: bool = True
    robot: str = "fetch"

    def __post_init__(self) -> None:
        # each stage checks its own fields; here only that each stage is its own config type
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = _STAGE_TYPES.get(f.name)
            if kind is not None and not isinstance(value, kind):
                raise InputError(
                    f"PipelineConfig.{f.name} must be a {kind.__name__}, got {type(value).__name__}"
                )
        if not isinstance(self.save_pictures, bool):
            raise InputError(
                f"PipelineConfig.save_pictures must be true or false, got {self.save_pictures!r}"
            )
        from contacthandover.robot.robots import ROBOTS

        if not isinstance(self.robot, str) or self.robot not in ROBOTS:
            raise InputError(f"robot {self.robot!r} is not known; use one of {', '.join(ROBOTS)}")


_STAGE_TYPES: dict[str, type] = {
    f.name: type(f.default_factory())
    for f in dataclasses.fields(PipelineConfig)
    if f.default_factory is not dataclasses.MISSING
}


# ---------------------------------------------------------------- JSON form


def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (tuple, list)):
        return [_encode(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalar
        return _encode(value.item())
    raise InputError(f"config value {value!r} ({type(value).__name__}) has no JSON form")


def config_to_json(config: Any) -> dict:
    """The fully resolved tree of a config dataclass as a JSON-ready dict (every field)."""
    if not dataclasses.is_dataclass(config):
        raise InputError(f"not a config dataclass: {type(config).__name__}")
    return _encode(config)


def _decode(tp: Any, value: Any, path: str) -> Any:
    origin = get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        arms = get_args(tp)
        if value is None and type(None) in arms:
            return None
        errors = []
        for arm in arms:
            if arm is type(None):
                continue
            try:
                return _decode(arm, value, path)
            except InputError as exc:
                errors.append(str(exc))
        raise InputError(errors[0] if errors else f"config field {path}: bad value {value!r}")
    if origin is Literal:
        if value not in get_args(tp):
            choices = ", ".join(map(str, get_args(tp)))
            raise InputError(f"config field {path}: {value!r} is not one of {choices}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise InputError(f"config field {path}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_decode(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise InputError(f"config field {path}: expected {len(args)} items, got {value!r}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_decode(a, v, f"{path}[{i}]") for i, (a, v) in pairs)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _from_dict(tp, value, path)
    if tp is Path:
        if not isinstance(value, str):
            raise InputError(f"config field {path}: expected a path string, got {value!r}")
        return Path(value)
    if tp is float:
        if isinstance(value, str) and value in ("inf", "-inf", "nan"):
            return float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"config field {path}: expected a number, got {value!r}")
        return float(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"config field {path}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"config field {path}: expected an integer, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise InputError(f"config field {path}: expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise InputError(f"config field {path}: cannot read type {tp!r}")


def _from_dict(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise InputError(f"config field {path or '(root)'}: expected an object, got {data!r}")
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{path}." if path else ""
        raise InputError(
            f"config field {where}{unknown[0]} is not a setting of {cls.__name__}; "
            f"known: {', '.join(sorted(names))}"
        )
    kwargs = {
        name: _decode(hints[name], data[name], f"{path}.{name}" if path else name)
        for name in names
        if name in data
    }
    return cls(**kwargs)


def config_from_json(data: dict, cls: type = PipelineConfig) -> Any:
    """The config dataclass ``cls`` from its JSON form (`config_to_json`); fields missing
    from ``data`` take their defaults; an unknown field or a badly typed value raises
    `InputError` naming the field."""
    data = {k: v for k, v in data.items() if k != "version"} if isinstance(data, dict) else data
    return _from_dict(cls, data, "")


def config_file_json(config: Any) -> dict:
    """config.json's content: the version and the resolved tree."""
    return {"version": CONFIG_JSON_VERSION, **config_to_json(config)}


def write_config_json(config: Any, path: Path) -> Path:
    from contacthandover.storage import write_text_atomic

    text = json.dumps(config_file_json(config), indent=1, allow_nan=False) + "\n"
    return write_text_atomic(Path(path), text)  # whole or not at all


def read_config_json(path: Path, cls: type = PipelineConfig) -> Any:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read config {path}: {exc}") from exc
    return config_from_json(data, cls)


# fields added to PipelineConfig after runs were recorded without them, by dotted path, with
# the value every such run had: a config.json that lacks one is read with it (a resume
# compares like with like), and a config at that value hashes as before the field existed
LEGACY_DEFAULTS: dict[str, Any] = {"robot": "fetch", "take.squeeze_at": "close"}


def _parent(tree: dict, dotted: str) -> tuple[dict | None, str]:
    """(the dict holding the leaf of ``dotted`` in ``tree``, or None; the leaf's key)."""
    *parents, leaf = dotted.split(".")
    node: Any = tree
    for key in parents:
        node = node.get(key) if isinstance(node, dict) else None
    return (node if isinstance(node, dict) else None), leaf


def with_legacy_defaults(on_file: dict, current: dict) -> dict:
    """A recorded config tree with the `LEGACY_DEFAULTS` it lacks and `current` has."""
    out = copy.deepcopy(on_file)
    for dotted, value in LEGACY_DEFAULTS.items():
        node, leaf = _parent(out, dotted)
        now, _ = _parent(current, dotted)
        if node is not None and now is not None and leaf in now and leaf not in node:
            node[leaf] = value
    return out


def config_sha256(config: Any) -> str:
    """sha256 of the canonical JSON form (sorted keys, no whitespace) of the resolved tree; a
    `PipelineConfig` field at its `LEGACY_DEFAULTS` value is left out (the config hashes as
    it did before the field existed)."""
    tree = config_to_json(config)
    if isinstance(config, PipelineConfig):
        tree = copy.deepcopy(tree)
        for dotted, value in LEGACY_DEFAULTS.items():
            node, leaf = _parent(tree, dotted)
            if node is not None and node.get(leaf, ...) == value:
                del node[leaf]
    text = json.dumps(tree, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def flatten(tree: Any, prefix: str = "") -> dict[str, Any]:
    """``{"rerank.rank_by": "score", ...}``: the leaves of a JSON tree by dotted path."""
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for k, v in tree.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    return {prefix: tree}


def config_diff(config: Any, base: Any) -> dict[str, Any]:
    """The leaves of ``config`` that differ from ``base`` (dotted path -> config's value)."""
    a = flatten(config_to_json(config) if dataclasses.is_dataclass(config) else config)
    b = flatten(config_to_json(base) if dataclasses.is_dataclass(base) else base)
    return {k: v for k, v in a.items() if k not in b or b[k] != v} | {
        k: None for k in b if k not in a
    }


def first_difference(a: dict, b: dict) -> str | None:
    """The dotted path of the first field (in ``a``'s order) where two JSON trees differ,
    None if they are equal."""
    fa, fb = flatten(a), flatten(b)
    for k in list(fa) + [k for k in fb if k not in fa]:
        if fa.get(k, ...) != fb.get(k, ...):
            return k
    return None
