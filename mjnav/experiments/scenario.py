"""Scenario files: the paper's experiments as TOML that ``mjnav run`` executes.

A scenario names a base configuration (``[env]``, ``[policy]``, ``[train]``), the
variants it compares (``[[variant]]``, each overriding any of the three), the seeds
every variant is trained with, the evaluations run on each trained policy
(``[[eval]]``: backend, episodes, env and physics overrides), an optional rollout
video (``[video]``) and what the report plots (``[report]``)::

    [scenario]
    name = "paper_fig2_abstraction"
    description = "..."
    seeds = [0, 1]

    [env]
    density = 0.15

    [[variant]]
    name = "mlp"
    policy = { abstractor = "mlp" }

    [[eval]]
    name = "density_0.25"
    episodes = 3000
    env = { density = 0.25 }

The paper's figures add three tables:

- ``[[eval]] channel = "zero" | "shuffle"``: the same evaluation with the received
  messages zeroed or shuffled across episodes (the report's "Is the channel used?");
  ``mask = "all" | "random"`` the same with the MLP abstractor's mask replaced by the
  whole view graph or a random mask of its size;
- ``[analysis]``: the channel and abstraction probes on every trained policy;
- ``[[claim]]``: a claim of the paper as comparisons (``compare = ["mlp > none"]``) of
  one metric on an evaluation or on the training curves, decided in the report's
  "Claims" section (``mjnav.experiments.reports.verdicts``); ``paper = false`` marks a
  comparison the paper does not make (its own table in the report).

A scenario can also evaluate policies it does not train: ``[scenario] train_from`` names
another run for all its variants (Fig. 3 on Fig. 2's policies), a variant's ``policies``
names one run's variant (Fig. 4's all14 is Fig. 2's MLP).

A scenario can extend another (``[scenario] extends = "paper_fig2_abstraction"``, a
shipped name, a file beside it, or a path): it starts from that file's tables, its own
keys replace the parent's key by key in ``[scenario]``, ``[env]``, ``[policy]``,
``[train]``, ``[video]``, ``[report]`` and ``[analysis]``, and its ``[[variant]]``,
``[[eval]]`` and ``[[claim]]`` entries replace the parent's entry of the same name
whole, or are added after them; nothing inherited can be removed. It must name itself
(``[scenario] name``), so its runs never land in the parent's folder; an error in an
inherited key names the child's file and the parent it comes from::

    [scenario]
    extends = "paper_fig2_abstraction"
    name = "paper_fig2_abstraction_8m"

    [train]
    total_steps = 8000000

Every key is validated when the file is loaded: the configuration of every variant
and of every evaluation is built once, so a typo fails before any training starts.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mjnav.envs.registry import check_backend
from mjnav.experiments.training import TRAINERS
from mjnav.world.config import ConfigError, NavConfig, did_you_mean, from_dict
from mjnav.world.data_files import data_dir

SCENARIO_DIR = data_dir("scenarios")
TABLES = (
    "scenario",
    "env",
    "policy",
    "train",
    "variant",
    "eval",
    "video",
    "report",
    "analysis",
    "claim",
)


@dataclass(frozen=True)
class Header:
    name: str
    """Scenario name; the run directory is ``runs/<name>`` by default."""
    description: str = ""
    """What the scenario reproduces (the paper's figure and claim)."""
    seeds: tuple[int, ...] = (0,)
    """Training seeds of every variant."""
    backend: str = "grid"
    """Env backend the policies train on."""
    physics: dict[str, Any] = field(default_factory=dict)
    """MuJoCo backend options of training (``backend = "mujoco"`` only), e.g.
    ``{ preset = "realistic" }``."""
    trainer: str = "local"
    """Training engine: ``local`` (torch.multiprocessing) or ``ray``."""
    train_from: str = ""
    """Another scenario whose trained policies this one evaluates, e.g. Fig. 3 on Fig. 2's:
    its run directory, relative to the folder that holds this run's (``runs/``), or a
    path. This scenario then trains nothing; its variants and seeds must exist there."""


@dataclass(frozen=True)
class Variant:
    name: str
    env: dict[str, Any] = field(default_factory=dict)
    policy: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    policies: str = ""
    """This variant's trained policies are another run's, ``<run directory>/<variant>``
    relative to the folder that holds this run's (``runs/``), e.g. Fig. 4's all14 is
    ``"paper_fig2_abstraction/mlp"``: it is not trained again, its training curve is
    copied, and its evaluations are written here. Its configuration must be that run's."""


@dataclass(frozen=True)
class EvalSpec:
    name: str
    """Name of the evaluation (``eval/<name>.json`` in each seed's directory)."""
    backend: str = "grid"
    """``grid`` or ``mujoco``."""
    episodes: int = 100
    """Episodes, seeds ``seed .. seed + episodes - 1``."""
    seed: int = 10_000
    """First episode seed (apart from training seeds)."""
    greedy: bool = False
    """Most likely moves, message symbols and abstractions instead of sampled ones
    (``learners.networks.policy.set_greedy``)."""
    batched: bool = True
    """Grid only: play all episodes at once (``learners.evaluation.batch``, same mazes, faster);
    false plays them one by one exactly as the MuJoCo evaluations do, so that the two
    backends see the same action samples (for transfer comparisons)."""
    env: dict[str, Any] = field(default_factory=dict)
    """Overrides of the training env (density, size, max_steps, ...)."""
    physics: dict[str, Any] = field(default_factory=dict)
    """MuJoCo backend options (perception = "camera" | "oracle", ...)."""
    baselines: tuple[str, ...] = ()
    """Baselines (``learners.evaluation.baselines``) played on the same episodes, reported beside
    the learned policies as variants ``baseline-<name>``."""
    channel: str = "intact"
    """Test-time intervention on the received messages (grid, batched): ``intact``,
    ``zero`` (all-zero bits) or ``shuffle`` (another episode's messages of the same step);
    see ``learners.evaluation.batch``. The report sets each beside the intact evaluation
    of the same setting: the drop is what the channel is worth."""
    mask: str = "sampled"
    """Test-time mask of an MLP abstractor (grid, batched): ``sampled`` (its own),
    ``all`` (every node and edge kept) or ``random`` (a random mask with the sampled
    one's kept edges per relation and kept nodes, view by view); see
    ``learners.networks.random_masks``. Variants without an MLP abstractor skip an
    evaluation with another mask than ``sampled``. Every evaluation records what its
    masks kept."""


@dataclass(frozen=True)
class VideoSpec:
    backend: str = "mujoco"
    variant: str = ""
    """Variant whose first seed is filmed; empty for the first variant."""
    seed: int = 10_000
    """Episode seed."""
    max_steps: int = 0
    """Decision steps filmed at most; 0: the whole episode (the env's ``max_steps``)."""
    physics: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ReportSpec:
    curves: tuple[str, ...] = ("reward", "timeout")
    """Metrics plotted against training steps (columns of metrics.csv)."""
    bars: tuple[str, ...] = ()
    """Evaluations shown as bar charts of reward and timeout per variant."""


@dataclass(frozen=True)
class AnalysisSpec:
    """``[analysis]``: the probes of ``learners.evaluation.probes`` on every trained
    policy (``<variant>/seed_<s>/analysis/probes.json``): the channel's mutual
    information for policies with messages, what the MLP abstractor keeps."""

    episodes: int = 0
    """Grid episodes per policy in the training setting; 0: no analysis."""
    seed: int = 10_000
    """First episode seed."""
    variants: tuple[str, ...] = ()
    """Variants probed; empty: every variant."""


CLAIM_OPERATORS = (">", "<")
CLAIM_ROLES = ("primary", "secondary", "exploratory")
"""What a claim's test is for (``ClaimSpec.role``): each role is its own family of
comparisons in a report, with its own multiplicity correction."""


@dataclass(frozen=True)
class ClaimSpec:
    """``[[claim]]``: one claim of the paper, decided in the report
    (``mjnav.experiments.reports.verdicts``)."""

    name: str
    text: str = ""
    """The paper's words (for a claim with ``paper = false``, what it compares and why)."""
    compare: tuple[str, ...] = ()
    """Comparisons that must all hold, each ``"a > b"`` or ``"a < b"``: variant a's
    ``metric`` above (below) variant b's; a baseline is ``baseline-<name>``."""
    metric: str = "reward"
    eval: str = ""
    """The evaluation compared (each seed's mean over its episodes); empty: the training
    curve (each seed's mean over its periodic evaluations). Either way the comparison is
    a t test over seeds (``mjnav.experiments.reports.verdicts``)."""
    paper: bool = True
    """False: a comparison the paper does not make (e.g. its claim measured in SPL where
    reward sits at its ceiling), decided the same way and reported apart from the
    paper's claims."""
    role: str = ""
    """``primary``: the test of one of the paper's questions, in its primary metric (one
    metric per question); ``secondary``: another metric or check planned with it;
    ``exploratory``: a comparison added after the data were seen. Empty: ``primary``
    for a claim of the paper, ``exploratory`` for one with ``paper = false``."""

    @property
    def family(self) -> str:
        """The role, resolved: the family of comparisons whose p-values are adjusted
        together."""
        return self.role or ("primary" if self.paper else "exploratory")

    def comparisons(self) -> list[tuple[str, str, str]]:
        """(a, operator, b) of every entry of ``compare``."""
        out = []
        for text in self.compare:
            parts = text.split()
            if len(parts) != 3 or parts[1] not in CLAIM_OPERATORS:
                raise ConfigError(
                    f"claim {self.name!r}: compare entry {text!r} is invalid: expected "
                    "'<variant> > <variant>' or '<variant> < <variant>'"
                )
            out.append((parts[0], parts[1], parts[2]))
        return out


@dataclass(frozen=True)
class Scenario:
    header: Header
    env: dict[str, Any]
    policy: dict[str, Any]
    train: dict[str, Any]
    variants: tuple[Variant, ...]
    evals: tuple[EvalSpec, ...]
    video: VideoSpec | None
    report: ReportSpec
    path: Path
    analysis: AnalysisSpec = AnalysisSpec()
    claims: tuple[ClaimSpec, ...] = ()

    @property
    def name(self) -> str:
        return self.header.name

    def variant(self, name: str) -> Variant:
        for v in self.variants:
            if v.name == name:
                return v
        raise ConfigError(
            f"scenario {self.name!r} has no variant {name!r}; it has {[v.name for v in self.variants]}"
        )

    def variant_config(self, variant: Variant) -> dict[str, dict[str, Any]]:
        """The merged env/policy/train tables of one variant (base table, then overrides)."""
        return {
            "env": {**self.env, **variant.env},
            "policy": {**self.policy, **variant.policy},
            "train": {**self.train, **variant.train},
        }

    def eval_env(self, variant: Variant, spec: EvalSpec) -> NavConfig:
        return NavConfig.from_dict({**self.variant_config(variant)["env"], **spec.env})


def beside(out: Path, source: str) -> Path:
    """A run named in a scenario (``train_from``, a variant's ``policies``) as a path:
    absolute or existing as given, else beside the run directory ``out``. Where ``out``
    is a run kept in ``results/<scenario>/runs`` and nothing is beside it, the other
    scenario's kept runs: ``results/<source's first part>/runs/<the rest>``."""
    path = Path(source)
    if path.is_absolute() or path.exists():
        return path
    near = out.parent / source
    if not near.exists() and out.name == "runs" and path.parts:
        kept = out.parent.parent / path.parts[0] / "runs" / Path(*path.parts[1:])
        if kept.exists():
            return kept
    return near


def find_scenario(name_or_path: str | Path) -> Path:
    """A scenario file by path, or by name among the shipped ``scenarios/`` (``data_dir``)."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"scenario file {str(path)!r} does not exist")
        return path
    candidate = SCENARIO_DIR / f"{name_or_path}.toml"
    if not candidate.is_file():
        known = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
        hint = did_you_mean(str(name_or_path), known)
        raise ConfigError(
            f"unknown scenario {str(name_or_path)!r}{hint}; known: {', '.join(known)}"
        )
    return candidate


def parse_override(text: str) -> tuple[str, str, Any]:
    """``"env.size=9"`` → ("env", "size", 9); the value is read as TOML (strings quoted)."""
    key, sep, raw = text.partition("=")
    table, dot, name = key.strip().partition(".")
    tables = ("scenario", "env", "policy", "train")
    if not sep or not dot or table not in tables or not name:
        hint = did_you_mean(table, tables) if sep and dot and name else ""
        raise ConfigError(
            f"override {text!r} is invalid{hint}: expected TABLE.KEY=VALUE with TABLE one of "
            "scenario, env, policy, train (e.g. env.size=9)"
        )
    if (table, name) == ("scenario", "extends"):
        raise ConfigError(
            f"override {text!r} is invalid: what a scenario extends is set in its file "
            "([scenario] extends), not by an override"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: take it as a string
    return table, name, value


def load_scenario(
    name_or_path: str | Path, validate: bool = True, overrides: Sequence[str] = ()
) -> Scenario:
    """Load a scenario; ``overrides`` (``TABLE.KEY=VALUE``) replace base-table values."""
    path = find_scenario(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    data = _extend(path, data, (path.resolve(),))
    parents = data.pop("_extends_chain", ())
    for text in overrides:
        table, name, value = parse_override(text)
        data.setdefault(table, {})[name] = value
    unknown = set(data) - set(TABLES)
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {sorted(unknown)}; expected {list(TABLES)}")
    try:
        scenario = Scenario(
            header=_section(path, "scenario", Header, data.get("scenario", {}), required=True),
            env=_table(path, data, "env"),
            policy=_table(path, data, "policy"),
            train=_table(path, data, "train"),
            variants=tuple(_variants(path, data.get("variant", []))),
            evals=tuple(_section(path, "eval", EvalSpec, e) for e in _list(path, data, "eval")),
            video=_section(path, "video", VideoSpec, data["video"]) if "video" in data else None,
            report=_section(path, "report", ReportSpec, data.get("report", {})),
            path=path,
            analysis=_section(path, "analysis", AnalysisSpec, data.get("analysis", {})),
            claims=tuple(_section(path, "claim", ClaimSpec, c) for c in _list(path, data, "claim")),
        )
        if validate:
            validate_scenario(scenario)
    except ConfigError as exc:
        if not parents:
            raise
        raise ConfigError(f"{exc} (tables inherited from {', '.join(parents)})") from None
    return scenario


#: Tables an extending scenario merges key by key, and arrays of tables it merges by name.
MERGED_TABLES = ("scenario", "env", "policy", "train", "video", "report", "analysis")
NAMED_ENTRIES = ("variant", "eval", "claim")


def _extend(path: Path, data: dict[str, Any], chain: tuple[Path, ...]) -> dict[str, Any]:
    """``data`` merged onto the scenario its ``[scenario] extends`` names (recursively)."""
    header = data.get("scenario", {})
    if not isinstance(header, Mapping) or "extends" not in header:
        return data
    parent_name = header["extends"]
    if not isinstance(parent_name, str) or not parent_name:
        raise ConfigError(
            f"{path}: [scenario] extends={parent_name!r} is invalid: expected a scenario name "
            "or file"
        )
    if "name" not in header:
        raise ConfigError(
            f"{path}: [scenario] extends {parent_name!r} but has no name of its own: its runs "
            "would land in the parent's folder"
        )
    named = Path(parent_name)
    beside_it = path.parent / (named if named.suffix == ".toml" else f"{parent_name}.toml")
    try:
        parent_path = beside_it if beside_it.is_file() else find_scenario(parent_name)
    except ConfigError as exc:
        raise ConfigError(f"{path}: [scenario] extends {parent_name!r}: {exc}") from None
    if parent_path.resolve() in chain:
        cycle = " → ".join(p.name for p in (*chain, parent_path.resolve()))
        raise ConfigError(f"{path}: [scenario] extends makes a cycle: {cycle}")
    try:
        parent = tomllib.loads(parent_path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{parent_path}: not valid TOML: {exc}") from None
    parent = _extend(parent_path, parent, (*chain, parent_path.resolve()))
    merged: dict[str, Any] = dict(parent)
    for key, value in data.items():
        if key in MERGED_TABLES and isinstance(value, Mapping):
            base = parent.get(key, {})
            merged[key] = {**(base if isinstance(base, Mapping) else {}), **value}
        elif key in NAMED_ENTRIES and isinstance(value, list):
            entries = list(_list(parent_path, parent, key))
            names = [e.get("name") if isinstance(e, Mapping) else None for e in entries]
            for entry in value:
                name = entry.get("name") if isinstance(entry, Mapping) else None
                if name is not None and name in names:
                    entries[names.index(name)] = entry
                else:
                    entries.append(entry)
                    names.append(name)
            merged[key] = entries
        else:
            merged[key] = value
    merged["scenario"] = {k: v for k, v in merged["scenario"].items() if k != "extends"}
    merged["_extends_chain"] = (str(parent_path), *parent.get("_extends_chain", ()))
    return merged


def _section(path: Path, name: str, cls: type, values: Any, required: bool = False) -> Any:
    if not isinstance(values, Mapping):
        raise ConfigError(f"{path}: [{name}] must be a table")
    if required and not values:
        raise ConfigError(f"{path}: missing [{name}] table")
    try:
        return from_dict(cls, values)
    except ConfigError as exc:
        raise ConfigError(f"{path}: [{name}] {exc}") from None


def _table(path: Path, data: Mapping[str, Any], name: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, Mapping):
        raise ConfigError(f"{path}: [{name}] must be a table")
    return dict(value)


def _list(path: Path, data: Mapping[str, Any], name: str) -> list[Any]:
    value = data.get(name, [])
    if not isinstance(value, list):
        raise ConfigError(f"{path}: [[{name}]] must be an array of tables")
    return value


def _variants(path: Path, values: Any) -> list[Variant]:
    if not isinstance(values, list) or not values:
        values = [{"name": "default"}] if values in ([], None) else values
    variants = [_section(path, "variant", Variant, v) for v in values]
    names = [v.name for v in variants]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: variant names repeat: {names}")
    return variants


def validate_scenario(scenario: Scenario) -> None:
    """Build every configuration the scenario will use; raise on the first bad key."""
    from mjnav.experiments.training import (
        train_spec,  # lazily: torch is only needed past this point
    )

    where = scenario.path
    h = scenario.header
    if h.trainer not in TRAINERS:
        raise ConfigError(
            f"{where}: [scenario] trainer={h.trainer!r} is invalid: expected one of {tuple(TRAINERS)}"
        )
    if not h.seeds:
        raise ConfigError(f"{where}: [scenario] seeds must list at least one seed")
    for variant in scenario.variants:
        merged = scenario.variant_config(variant)
        try:
            train_spec(merged, seed=h.seeds[0], backend=h.backend, physics=h.physics)
        except ConfigError as exc:
            raise ConfigError(f"{where}: variant {variant.name!r}: {exc}") from None
        for spec in scenario.evals:
            try:
                scenario.eval_env(variant, spec)
                _check_backend(spec.backend, spec.physics)
            except ConfigError as exc:
                raise ConfigError(f"{where}: eval {spec.name!r}: {exc}") from None
    if scenario.video is not None:
        if scenario.video.variant:
            scenario.variant(scenario.video.variant)
        _check_backend(scenario.video.backend, scenario.video.physics)
    from learners.evaluation.baselines import BASELINES

    for spec in scenario.evals:
        unknown = [b for b in spec.baselines if b not in BASELINES]
        if unknown:
            raise ConfigError(
                f"{where}: eval {spec.name!r}: unknown baselines {unknown}; expected names "
                f"from {sorted(BASELINES)}"
            )
    eval_names = {e.name for e in scenario.evals}
    missing = [b for b in scenario.report.bars if b not in eval_names]
    if missing:
        raise ConfigError(f"{where}: [report] bars name unknown evaluations {missing}")
    from learners.evaluation.batch import CHANNEL_INTERVENTIONS

    for spec in scenario.evals:
        if spec.channel not in CHANNEL_INTERVENTIONS:
            raise ConfigError(
                f"{where}: eval {spec.name!r}: channel={spec.channel!r} is "
                f"invalid: expected one of {CHANNEL_INTERVENTIONS}"
            )
        if spec.channel != "intact" and (spec.backend != "grid" or not spec.batched):
            raise ConfigError(
                f"{where}: eval {spec.name!r}: channel={spec.channel!r} needs "
                "backend='grid' with batched=true"
            )
        _check_mask(scenario, spec)
    _validate_analysis_and_claims(scenario)


def masks_variant(scenario: Scenario, variant: Variant) -> bool:
    """Whether ``variant`` has an MLP abstractor, so that ``[[eval]] mask`` applies to it."""
    policy = scenario.variant_config(variant)["policy"]
    return policy.get("abstractor", "mlp") == "mlp" and policy.get("encoder", "rgcn") == "rgcn"


def _check_mask(scenario: Scenario, spec: EvalSpec) -> None:
    """An ``[[eval]] mask`` names a mode, runs batched on the grid, and applies to a
    variant with an MLP abstractor (the others skip it)."""
    from learners.networks.random_masks import MASK_MODES

    where = f"{scenario.path}: eval {spec.name!r}: mask={spec.mask!r}"
    if spec.mask not in MASK_MODES:
        raise ConfigError(f"{where} is invalid: expected one of {MASK_MODES}")
    if spec.mask == "sampled":
        return
    if spec.backend != "grid" or not spec.batched:
        raise ConfigError(f"{where} needs backend='grid' with batched=true")
    if not any(masks_variant(scenario, v) for v in scenario.variants):
        raise ConfigError(
            f"{where} needs a variant with an MLP abstractor (abstractor='mlp'); "
            f"the variants are {[v.name for v in scenario.variants]}"
        )


def _validate_analysis_and_claims(scenario: Scenario) -> None:
    where, names = scenario.path, [v.name for v in scenario.variants]
    a = scenario.analysis
    if a.episodes < 0:
        raise ConfigError(f"{where}: [analysis] episodes={a.episodes} is invalid: expected ≥ 0")
    unknown = [v for v in a.variants if v not in names]
    if unknown:
        raise ConfigError(f"{where}: [analysis] variants {unknown} are not variants {names}")
    evals = {e.name: e for e in scenario.evals}
    seen = set()
    primary: dict[tuple[str, ...], ClaimSpec] = {}
    for claim in scenario.claims:
        if claim.name in seen:
            raise ConfigError(f"{where}: claim names repeat: {claim.name!r}")
        seen.add(claim.name)
        if claim.role not in ("", *CLAIM_ROLES):
            raise ConfigError(
                f"{where}: claim {claim.name!r}: role={claim.role!r} is invalid: expected "
                f"one of {CLAIM_ROLES}"
            )
        if not claim.compare:
            raise ConfigError(f"{where}: claim {claim.name!r} compares nothing (compare = [])")
        from learners.evaluation.metrics import METRICS

        if claim.metric not in METRICS:
            raise ConfigError(
                f"{where}: claim {claim.name!r}: metric={claim.metric!r} is "
                f"invalid: expected one of {METRICS}"
            )
        if claim.eval and claim.eval not in evals:
            raise ConfigError(
                f"{where}: claim {claim.name!r}: eval {claim.eval!r} is not one of {sorted(evals)}"
            )
        try:
            pairs = claim.comparisons()
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if claim.family == "primary":
            for a_name, _, b_name in pairs:
                key = tuple(sorted((a_name, b_name)))
                other = primary.setdefault(key, claim)
                if other is not claim:
                    raise ConfigError(
                        f"{where}: claims {other.name!r} and {claim.name!r} both test "
                        f"{a_name} against {b_name} as primary ({other.metric} on "
                        f"{other.eval or 'the training curve'}, {claim.metric} on "
                        f"{claim.eval or 'the training curve'}): a question has one "
                        "primary test; give the other role = 'secondary'"
                    )
        baselines = {f"baseline-{b}" for b in evals[claim.eval].baselines} if claim.eval else set()
        for a_name, _, b_name in pairs:
            for v in (a_name, b_name):
                if v not in names and v not in baselines:
                    raise ConfigError(
                        f"{where}: claim {claim.name!r} names {v!r}: expected a "
                        f"variant of {names} or a baseline of its eval"
                    )


def _check_backend(backend: str, physics: Mapping[str, Any]) -> None:
    check_backend(backend)
    if physics:
        if backend != "mujoco":
            raise ConfigError(f"physics options {sorted(physics)} need backend='mujoco'")
        from mjnav.physics.config import PhysicsConfig

        PhysicsConfig.from_dict(physics)
