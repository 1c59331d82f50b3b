"""The one methods registry: a method is a name, a one-line description, a category and a
function from the base `PipelineConfig` to that method's config.

This is the only place a method's name appears: stages read their config switches
(``rerank.rank_by``, ``orientation.mode``, ...), the pipeline resolves ``--method`` here, and
the benchmark, tables and reports list methods (and their categories) from here.

Categories: ``"paper"`` (ContactHandover itself), ``"ablation"`` (the paper's A1-A4),
``"oracle"`` (ceilings that read the ground truth: not runnable methods in deployment, and
tables label them so), ``"extension"`` (methods beyond the paper).

The paper's methods (ours, A1-A4) also carry their row of the paper's Table I
(`PaperRow`, ``paper=``): the figures the tables and the report print beside this run's.

Adding a method is one entry::

    @register("a5", "ablation", "grasp by S only (rerank.rank_by=score)", "rerank.rank_by")
    def _a5(base: PipelineConfig) -> PipelineConfig:
        return replace(base, rerank=replace(base.rerank, rank_by="score"))

The declared fields (after the description) are the dotted config fields the variant
changes; the tests check that a method differs from its base exactly there and that the
description names each of them. Registration order matters: a method's position in the
registry seeds its random stream (``np.random.default_rng([seed, index])``), so append new
methods at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal, get_args

from contacthandover.config import PipelineConfig, config_diff
from contacthandover.errors import InputError

Category = Literal["paper", "ablation", "oracle", "extension"]
CATEGORIES: tuple[str, ...] = get_args(Category)
CATEGORY_LABELS = {
    "paper": "method of the paper",
    "ablation": "ablation of the paper",
    "oracle": "oracle (a ceiling that reads the ground truth, not a runnable method)",
    "extension": "extension beyond the paper",
}


@dataclass(frozen=True)
class PaperRow:
    """A method's row of Table I of Wang et al. 2024 (ContactHandover): the mean visibility,
    reachability and success over the paper's 27 ContactDB ``use`` objects, scored against
    the ground-truth participant maps; **fractions** in [0, 1] (the paper prints percent:
    71.7 % is 0.717)."""

    visibility: float
    reachability: float
    success: float


@dataclass(frozen=True)
class Method:
    """A registered method: ``variant(base) -> config``; ``fields`` the dotted config fields
    the variant changes; ``paper`` its row of the paper's Table I (None for a method the
    paper does not report)."""

    name: str
    category: Category
    description: str
    fields: tuple[str, ...]
    variant: Callable[[PipelineConfig], PipelineConfig]
    paper: PaperRow | None = None

    def config(self, base: PipelineConfig | None = None) -> PipelineConfig:
        """This method's config built from ``base`` (default `PipelineConfig()`)."""
        return self.variant(base if base is not None else PipelineConfig())

    @property
    def is_oracle(self) -> bool:
        return self.category == "oracle"

    def to_json(self, base: PipelineConfig | None = None) -> dict:
        """``{"name", "description", "category", "config"}``; config: the fields where this
        method differs from ``base``."""
        base = base if base is not None else PipelineConfig()
        return {
            "name": self.name,
            "description": self.description,
            "category": self.category,
            "config": config_diff(self.config(base), base),
        }


REGISTRY: dict[str, Method] = {}


def register(
    name: str, category: Category, description: str, *fields: str, paper: PaperRow | None = None
):
    """Decorator: register ``variant`` under ``name`` (see the module docstring); ``paper``:
    its row of the paper's Table I, if the paper reports it."""
    if category not in CATEGORIES:
        raise InputError(f"method {name}: unknown category '{category}'; use one of {CATEGORIES}")

    def wrap(variant: Callable[[PipelineConfig], PipelineConfig]):
        if name in REGISTRY:
            raise InputError(f"method '{name}' is registered twice")
        REGISTRY[name] = Method(name, category, description, tuple(fields), variant, paper)
        return variant

    return wrap


def names(*categories: str) -> tuple[str, ...]:
    """Method names in registry order (only those of ``categories`` when given)."""
    return tuple(m.name for m in REGISTRY.values() if not categories or m.category in categories)


def get(name: str) -> Method:
    """The method called ``name``; `InputError` naming the choices otherwise."""
    if name not in REGISTRY:
        raise InputError(f"unknown method '{name}'; use one of {', '.join(REGISTRY)}")
    return REGISTRY[name]


def method_config(name: str, base: PipelineConfig | None = None) -> PipelineConfig:
    """The config of method ``name`` built from ``base``."""
    return get(name).config(base)


def stream_index(name: str) -> int:
    """The method's position in the registry: the second word of its random stream."""
    return list(REGISTRY).index(get(name).name)


def category_of(name: str) -> str | None:
    """The category of a registered method, None for a name the registry does not know."""
    method = REGISTRY.get(name)
    return method.category if method is not None else None


def paper_of(name: str) -> PaperRow | None:
    """The paper's Table I row of a registered method; None for a method the paper does not
    report or a name the registry does not know."""
    method = REGISTRY.get(name)
    return method.paper if method is not None else None


def parse_methods(text: str) -> tuple[str, ...]:
    """``"all"``, or a comma list of method names and/or categories (``"paper,ablation"``,
    ``"ours,a2"``), in registry order within each item; unknown names raise with the
    choices. A method's name wins over a category of the same name (``"oracle"`` is the
    method; its category, every ceiling, is ``"oracles"``)."""
    out: list[str] = []
    for item in (s.strip() for s in str(text).split(",")):
        if not item:
            continue
        if item == "all":
            out.extend(REGISTRY)
        elif item in REGISTRY:
            out.append(item)
        elif item in CATEGORIES:
            out.extend(names(item))
        elif item.endswith("s") and item[:-1] in CATEGORIES:
            out.extend(names(item[:-1]))
        else:
            raise InputError(
                f"unknown method '{item}'; use all, a category ({', '.join(CATEGORIES)}) or "
                f"one of {', '.join(REGISTRY)}"
            )
    if not out:
        raise InputError(f"no methods in '{text}'")
    return tuple(dict.fromkeys(out))


# ---------------------------------------------------------------- the paper's Table I
# ``paper=``: the method's row of the paper's Table I (`PaperRow`, fractions)


def _rank_by_score(base: PipelineConfig) -> PipelineConfig:
    return replace(base, rerank=replace(base.rerank, rank_by="score"))


def _orientation(base: PipelineConfig, mode: str) -> PipelineConfig:
    return replace(base, orientation=replace(base.orientation, mode=mode))


@register(
    "ours",
    "paper",
    "ContactHandover: grasp re-ranked by C = λS − (1 − λ)O, ergonomic handover position, "
    "contact cluster oriented toward the receiver's eyes (the base config)",
    paper=PaperRow(0.717, 0.902, 0.685),
)
def _ours(base: PipelineConfig) -> PipelineConfig:
    return base


@register(
    "a1",
    "ablation",
    "A1: highest-S grasp (rerank.rank_by=score); position and orientation as ours",
    "rerank.rank_by",
    paper=PaperRow(0.696, 0.880, 0.630),
)
def _a1(base: PipelineConfig) -> PipelineConfig:
    return _rank_by_score(base)


@register(
    "a2",
    "ablation",
    "A2: re-ranked grasp as ours, random reachable orientation (orientation.mode=random)",
    "orientation.mode",
    paper=PaperRow(0.620, 0.772, 0.511),
)
def _a2(base: PipelineConfig) -> PipelineConfig:
    return _orientation(base, "random")


@register(
    "a3",
    "ablation",
    "A3: highest-S grasp (rerank.rank_by=score), random reachable orientation "
    "(orientation.mode=random)",
    "rerank.rank_by",
    "orientation.mode",
    paper=PaperRow(0.652, 0.707, 0.500),
)
def _a3(base: PipelineConfig) -> PipelineConfig:
    return _orientation(_rank_by_score(base), "random")


@register(
    "a4",
    "ablation",
    "A4: highest-S grasp (rerank.rank_by=score), no delivery orientation: the post-grasp "
    "pose is kept (orientation.mode=keep)",
    "rerank.rank_by",
    "orientation.mode",
    paper=PaperRow(0.326, 0.000, 0.000),
)
def _a4(base: PipelineConfig) -> PipelineConfig:
    return _orientation(_rank_by_score(base), "keep")


# ---------------------------------------------------------------- extensions


@register(
    "ours+",
    "extension",
    "receiver-first (the project's default): the delivery pose with the best predicted "
    "visibility and reachability of the contact cluster under the presentation constraints "
    "(orientation.mode=receiver), grasp chosen for the delivery it allows among the top-k "
    "re-ranked (receiver_plan.grasp.delivery_aware=True)",
    "orientation.mode",
    "receiver_plan.grasp.delivery_aware",
)
def _ours_plus(base: PipelineConfig) -> PipelineConfig:
    plan = base.receiver_plan
    return replace(
        _orientation(base, "receiver"),
        receiver_plan=replace(plan, grasp=replace(plan.grasp, delivery_aware=True)),
    )


# ---------------------------------------------------------------- ceilings (issue 14)


def _majority_contacts(base: PipelineConfig) -> PipelineConfig:
    return replace(base, contacts=replace(base.contacts, source="ground_truth_majority"))


@register(
    "oracle-contacts",
    "oracle",
    "ceiling: ours with the ground-truth majority map (voxels in >= 50 % of the object's maps, "
    "at its pose) in place of the predicted contacts in the cluster, re-ranking and "
    "orientation (contacts.source=ground_truth_majority)",
    "contacts.source",
)
def _oracle_contacts(base: PipelineConfig) -> PipelineConfig:
    return _majority_contacts(base)


@register(
    "oracle-orientation",
    "oracle",
    "ceiling: ours' grasp; of ours' reachable orientation candidates, the one the metric "
    "scores best (orientation.mode=oracle)",
    "orientation.mode",
)
def _oracle_orientation(base: PipelineConfig) -> PipelineConfig:
    return _orientation(base, "oracle")


@register(
    "oracle",
    "oracle",
    "ceiling: both oracles, the ground-truth majority map for contacts "
    "(contacts.source=ground_truth_majority) and the best-scoring reachable orientation "
    "(orientation.mode=oracle)",
    "contacts.source",
    "orientation.mode",
)
def _oracle(base: PipelineConfig) -> PipelineConfig:
    return _orientation(_majority_contacts(base), "oracle")


@register(
    "oracle-contacts+",
    "oracle",
    "ceiling of ours+: its receiver-first delivery (orientation.mode=receiver, "
    "receiver_plan.grasp.delivery_aware=True) with the ground-truth majority map in place of "
    "the predicted contacts (contacts.source=ground_truth_majority); what ours+ loses to the "
    "contact model",
    "contacts.source",
    "orientation.mode",
    "receiver_plan.grasp.delivery_aware",
)
def _oracle_contacts_plus(base: PipelineConfig) -> PipelineConfig:
    return _majority_contacts(_ours_plus(base))


# ---------------------------------------------------------------- the take (issue 23)


@register(
    "ours+take",
    "extension",
    "ours+ whose grasp choice also asks whether the receiver's hand can take the predicted "
    "contacts: each of the top-k grasps' delivery value gains its predicted take, the share "
    "of the contact cluster a valid hand pose covers at that grasp's planned delivery, clear "
    "of the gripper (receiver_plan.grasp.take_aware=True; orientation.mode=receiver, "
    "receiver_plan.grasp.delivery_aware=True as ours+)",
    "orientation.mode",
    "receiver_plan.grasp.delivery_aware",
    "receiver_plan.grasp.take_aware",
)
def _ours_plus_take(base: PipelineConfig) -> PipelineConfig:
    plus = _ours_plus(base)
    plan = plus.receiver_plan
    return replace(plus, receiver_plan=replace(plan, grasp=replace(plan.grasp, take_aware=True)))


# ---------------------------------------------------------------- the contact rule (issue 27)


@register(
    "ours+share",
    "extension",
    "ours+ whose contacts are the expected share of the predicted probabilities (the most "
    "probable surface points up to their summed probability; contacts.rule=expected_share) "
    "instead of the paper's threshold; its cluster, grasp choice and delivery read that "
    "rule's largest cluster (orientation.mode=receiver, receiver_plan.grasp.delivery_aware="
    "True as ours+)",
    "contacts.rule",
    "orientation.mode",
    "receiver_plan.grasp.delivery_aware",
)
def _ours_plus_share(base: PipelineConfig) -> PipelineConfig:
    plus = _ours_plus(base)
    return replace(plus, contacts=replace(plus.contacts, rule="expected_share", threshold=None))
