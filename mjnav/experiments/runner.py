"""``mjnav run``: every phase of a scenario, resumable.

Phases, each skipped when its output already exists:

1. train every variant × seed, seed by seed (``<out>/<variant>/seed_<s>/``; a run interrupted
   mid-way resumes from its checkpoint, a finished one has ``train_done.json``; a run
   whose ``config.json`` differs from what the scenario and flags now ask for, e.g.
   another ``--total-steps``, is refused before anything is written: ``check_same_recipe``);
2. when a seed's variants are trained, evaluate each in every ``[[eval]]`` setting
   (``<out>/<variant>/seed_<s>/eval/<name>.json``) and probe it (``[analysis]``), and with
   the first seed play the baselines on the same episodes: one job each, run here or in
   ``eval_workers`` processes side by side (``run_jobs``);
3. record the rollout video of ``[video]`` (``<out>/videos/<variant>_seed<s>.mp4``);
4. write the report (``<out>/report.md``, ``<out>/plots/*.png``), always anew, and also
   after each seed but the last, so that a long figure has a report of the seeds done;
5. log the summary (``mjnav.experiments.summary``): the headline beside the baselines,
   a warning where the policy is not clearly above random moves, where to look.

Output directory layout::

    <out>/scenario.json                  the scenario's header, the command and every
                                         distinct command run in it (``commands``)
    <out>/<variant>/seed_<s>/config.json  resolved training config (TrainSpec)
    <out>/<variant>/seed_<s>/checkpoint.pt, metrics.csv, tb/, train_done.json
    <out>/<variant>/seed_<s>/policy.pt    the weights, once trained (kept alone in results/)
    <out>/<variant>/seed_<s>/eval/<name>.json
    <out>/videos/*.mp4
    <out>/report.md, <out>/plots/*.png
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

import mjnav
from mjnav.experiments.scenario import EvalSpec, Scenario, Variant, beside, masks_variant
from mjnav.experiments.summary import read_summary, summary_lines
from mjnav.experiments.training import make_agent, train_spec, trainer
from mjnav.world.config import as_dict
from mjnav.world.errors import UserError


@dataclass(frozen=True)
class Budget:
    """Caps for quick or reduced runs; None keeps the scenario's value."""

    total_steps: int | None = None
    episodes: int | None = None
    seeds: int | None = None
    """Use only the first N seeds."""


def seed_dir(out: Path, variant: Variant, seed: int) -> Path:
    return out / variant.name / f"seed_{seed}"


def reused_from(scenario: Scenario, variant: Variant) -> str:
    """The run (``[scenario] train_from``) or run/variant (``policies``) whose trained
    policies ``variant`` uses; "" when this scenario trains it."""
    if variant.policies:
        return variant.policies
    if scenario.header.train_from:
        return f"{scenario.header.train_from}/{variant.name}"
    return ""


def policy_dir(scenario: Scenario, out: Path, variant: Variant, seed: int) -> Path:
    """The directory of one trained policy (its ``checkpoint.pt`` or ``policy.pt``)."""
    source = reused_from(scenario, variant)
    return beside(out, source) / f"seed_{seed}" if source else seed_dir(out, variant, seed)


def run_scenario(
    scenario: Scenario,
    out: Path,
    budget: Budget = Budget(),
    command: str = "",
    log: Callable[[str], None] = print,
    quiet: bool = False,
    eval_workers: int = 1,
) -> Path:
    """Run or resume every phase; returns the report's path.

    ``eval_workers`` processes play a seed's evaluations, probes and baselines side by
    side (``run_jobs``); every job is seeded on its own, so the results do not depend on
    how many.
    """
    if eval_workers < 1:
        raise ValueError(f"eval_workers must be at least 1, got {eval_workers}")
    out.mkdir(parents=True, exist_ok=True)
    seeds = scenario.header.seeds[: budget.seeds] if budget.seeds else scenario.header.seeds
    check_runs(scenario, out, budget, seeds)  # before anything is written
    _write_meta(scenario, out, command, budget, seeds)
    # Seed by seed: whenever a run stops, every variant has the same seeds done, so a
    # figure produced over several resumed runs compares like with like at every stage.
    for k, seed in enumerate(seeds):
        for variant in scenario.variants:
            if reused_from(scenario, variant):
                require_trained(scenario, variant, seed, out)
            else:
                train_phase(scenario, variant, seed, out, budget, log, quiet)
        jobs = [
            job
            for variant in scenario.variants
            for job in [
                *(
                    eval_job(scenario, variant, seed, spec, out, budget, log)
                    for spec in scenario.evals
                ),
                analysis_job(scenario, variant, seed, out, budget, log),
            ]
        ]
        if k == 0:  # the baselines with the first seed: in the report from the first run on
            jobs += [
                baseline_job(scenario, spec, baseline, out, budget, log)
                for spec in scenario.evals
                for baseline in spec.baselines
            ]
        run_jobs([j for j in jobs if j is not None], eval_workers, log)
        if k < len(seeds) - 1:
            report_phase(scenario, out)  # a report of the seeds so far, for a long figure
    if scenario.video is not None:
        video_phase(scenario, out, seeds[0], log)
    report = report_phase(scenario, out)
    for line in summary_lines(read_summary(scenario, out, report, seeds, command)):
        log(line)
    return report


def check_runs(scenario: Scenario, out: Path, budget: Budget, seeds: Sequence[int]) -> None:
    """``check_same_recipe`` on every run the scenario would skip, resume or reuse: its
    own, and those its ``policies`` and ``train_from`` name (where they exist yet). A
    reused run is held to its env and policy, and to the ``[train]`` keys the scenario
    (or a budget flag) states: Fig. 3 states none, Fig. 4's 8M file states its budget."""
    for seed in seeds:
        for variant in scenario.variants:
            asked = variant_spec(scenario, variant, seed, budget).to_dict()
            if reused_from(scenario, variant):
                stated = set(scenario.variant_config(variant)["train"])
                stated |= {"total_steps", "eval_every"} if budget.total_steps is not None else set()
                stated |= {"eval_episodes"} if budget.episodes is not None else set()
                asked = {
                    "env": asked["env"],
                    "policy": asked["policy"],
                    "a3c": {k: v for k, v in asked["a3c"].items() if k in stated},
                }
            hint = (
                f"point {variant.name}'s policies (or train_from) at a run trained so"
                if reused_from(scenario, variant)
                else ""
            )
            check_same_recipe(policy_dir(scenario, out, variant, seed), asked, hint)


def train_phase(scenario, variant, seed, out, budget, log, quiet) -> None:
    train = trainer(scenario.header.trainer)  # ray joins RAY_ADDRESS when set (docs/ray.md)
    directory = seed_dir(out, variant, seed)
    spec = variant_spec(scenario, variant, seed, budget)
    check_same_recipe(directory, spec.to_dict())
    done = directory / "train_done.json"
    if done.exists():
        log(f"[train] {variant.name} seed {seed}: done, skipped")
        return
    resumed = (directory / "checkpoint.pt").exists()
    log(
        f"[train] {variant.name} seed {seed}: {'resuming' if resumed else 'starting'} "
        f"({spec.a3c.total_steps:,} steps, {spec.a3c.workers} workers)"
    )
    row = train(spec, directory, quiet=quiet)
    from learners.evaluation.evaluate import write_text_atomic

    write_text_atomic(done, json.dumps(row, indent=2) + "\n")  # whole, or the run is resumed


def variant_spec(scenario: Scenario, variant: Variant, seed: int, budget: Budget) -> Any:
    """The ``TrainSpec`` of one variant × seed: its tables with the budget's caps."""
    tables = scenario.variant_config(variant)
    if budget.total_steps is not None:
        tables["train"] = {**tables["train"], "total_steps": budget.total_steps}
        tables["train"]["eval_every"] = min(
            tables["train"].get("eval_every", 50_000), max(budget.total_steps // 2, 1)
        )
    if budget.episodes is not None:
        tables["train"] = {
            **tables["train"],
            "eval_episodes": min(
                tables["train"].get("eval_episodes", budget.episodes), budget.episodes
            ),
        }
    return train_spec(
        tables, seed=seed, backend=scenario.header.backend, physics=scenario.header.physics
    )


#: ``[train]`` keys a run may resume with changed: they do not change what it learns
#: (``minutes`` does: it ends the run and, with a linear schedule, sets its pace).
OPERATIONAL_KEYS = frozenset({"checkpoint_every_s", "max_restarts", "worker_timeout_s"})


def recipe_differences(saved: dict[str, Any], asked: dict[str, Any]) -> list[str]:
    """``table.key: run X, asked Y`` for every setting two ``TrainSpec.to_dict`` differ
    in, but ``OPERATIONAL_KEYS``; keys that only one side has (a config written by an
    older or newer mjnav) are not compared. The ``a3c`` table is named ``train``, as in
    the scenario files."""
    asked = json.loads(json.dumps(asked))  # tuples as lists, as config.json has them
    diffs = []
    for table in sorted(set(saved) & set(asked)):
        old, new = saved[table], asked[table]
        name = "train" if table == "a3c" else table
        if isinstance(old, dict) and isinstance(new, dict):
            diffs += [
                f"{name}.{k}: run {old[k]!r}, asked {new[k]!r}"
                for k in sorted(set(old) & set(new))
                if old[k] != new[k] and not (table == "a3c" and k in OPERATIONAL_KEYS)
            ]
        elif old != new:
            diffs.append(f"{name}: run {old!r}, asked {new!r}")
    return diffs


def check_same_recipe(directory: Path, asked: dict[str, Any], hint: str = "") -> None:
    """Refuse to skip, resume or reuse a run in ``directory`` that was started with other
    settings (its ``config.json``) than the scenario and flags now ask for: a finished
    2M-step run must not stand in a report for the 8M steps of ``--total-steps``, nor an
    interrupted one continue on another schedule. ``asked`` may hold only some tables
    (a ``train_from`` run is compared on env and policy). A directory with no checkpoint
    yet (killed before its first) is not checked: it starts afresh anyway."""
    path = directory / "config.json"
    if not path.exists() or not (
        (directory / "checkpoint.pt").exists() or (directory / "train_done.json").exists()
    ):
        return
    try:
        saved = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise UserError(
            f"{str(path)!r} is not valid JSON ({exc}); remove the run to retrain it"
        ) from None
    diffs = recipe_differences(saved, asked)
    if diffs:
        shown = "; ".join(diffs[:4]) + (f"; and {len(diffs) - 4} more" if len(diffs) > 4 else "")
        raise UserError(
            f"{str(directory)!r} was trained with other settings than asked ({shown}): "
            + (hint or "give the new settings their own --out, or rerun with the run's own")
        )


def require_trained(scenario: Scenario, variant: Variant, seed: int, out: Path) -> None:
    """A reused policy must be trained where it comes from (else one clear error); its
    training curve is copied here, for the report."""
    directory = policy_dir(scenario, out, variant, seed)
    if not (directory / "train_done.json").exists():
        run = reused_from(scenario, variant).split("/")[0]
        raise UserError(
            f"{scenario.name} uses the policies of {run!r}, but {variant.name} seed {seed} is "
            f"not trained in {str(directory)!r}: run `mjnav run {run}` first"
        )
    curve = directory / "metrics.csv"
    if variant.policies and curve.exists():
        here = seed_dir(out, variant, seed)
        here.mkdir(parents=True, exist_ok=True)
        (here / "metrics.csv").write_bytes(curve.read_bytes())


@dataclass(frozen=True)
class Job:
    """One evaluation, probe or baseline still to do: ``run(*args)`` writes its JSON."""

    label: str
    """What it does, for the log (``[eval] mlp seed 0 density_0.15: 1000 episodes ...``)."""
    run: Callable[..., Any]
    """A module-level function, so that a spawned worker process can run it."""
    args: tuple[Any, ...]


def run_jobs(jobs: Sequence[Job], workers: int, log: Callable[[str], None]) -> None:
    """Run ``jobs`` here one by one, or in ``workers`` spawned processes (one torch thread
    each); each job logs its label when it starts here or is queued, and its wall time
    when it ends. A failing job stops the rest (those done are written, and skipped when
    the run resumes) and its error is raised here. Ctrl-C or SIGTERM (a KeyboardInterrupt
    here) ends the worker processes at once: the jobs they had not finished are lost and
    run again on resuming."""
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            log(job.label)
            _finished(log, job, _run_job(job))
        return
    import multiprocessing
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

    from learners.training.child_signals import interrupts_blocked_for_children

    context = multiprocessing.get_context("spawn")  # never fork torch or a renderer
    size = min(workers, len(jobs))
    pool = ProcessPoolExecutor(size, mp_context=context, initializer=_worker_init)
    try:
        futures = {}
        # The pool starts its processes in ``submit``: they inherit SIGINT blocked.
        with interrupts_blocked_for_children():
            for job in jobs:
                log(f"{job.label} (queued for {size} worker processes)")
                futures[pool.submit(_run_job, job)] = job
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in done:
                _finished(log, futures[future], future.result())  # raises a job's error here
    except KeyboardInterrupt:  # SIGTERM reached this process alone: do not wait on the jobs
        for proc in multiprocessing.active_children():
            proc.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _worker_init() -> None:
    import torch

    from learners.training.child_signals import ignore_interrupts

    ignore_interrupts()  # Ctrl-C: the parent ends the pool
    torch.set_num_threads(1)


def _run_job(job: Job) -> float:
    start = time.perf_counter()
    job.run(*job.args)
    return time.perf_counter() - start


def _finished(log: Callable[[str], None], job: Job, seconds: float) -> None:
    log(f"{job.label.split(':')[0]}: finished in {seconds:.0f} s")


def analysis_job(scenario, variant, seed, out, budget, log) -> Job | None:
    """``[analysis]``: the channel and abstraction probes of one policy."""
    spec = scenario.analysis
    if spec.episodes == 0 or (spec.variants and variant.name not in spec.variants):
        return None
    path = seed_dir(out, variant, seed) / "analysis" / "probes.json"
    if path.exists():
        log(f"[analysis] {variant.name} seed {seed}: done, skipped")
        return None
    episodes = min(spec.episodes, budget.episodes) if budget.episodes else spec.episodes
    label = f"[analysis] {variant.name} seed {seed}: probes on {episodes} grid episodes"
    return Job(
        label,
        _analyse,
        (scenario, variant, seed, policy_dir(scenario, out, variant, seed), episodes, path),
    )


def _analyse(scenario, variant, seed, trained_dir: Path, episodes: int, path: Path) -> None:
    from learners.evaluation.evaluate import write_text_atomic
    from learners.evaluation.probes import probe_policies
    from mjnav.experiments.training import check_env_matches, load_trained

    spec = scenario.analysis
    env_cfg = mjnav.NavConfig.from_dict(scenario.variant_config(variant)["env"])
    trained, models = load_trained(trained_dir)
    check_env_matches(trained.env, env_cfg)
    result = probe_policies(models, trained.policy, env_cfg, episodes, spec.seed, seed)
    write_text_atomic(
        path, json.dumps({"variant": variant.name, "train_seed": seed, **result}, indent=1) + "\n"
    )


def eval_job(scenario, variant, seed, spec: EvalSpec, out, budget, log) -> Job | None:
    """One ``[[eval]]`` setting of one trained policy (None when done, or when it masks
    an abstractor the variant does not have)."""
    if spec.mask != "sampled" and not masks_variant(scenario, variant):
        return None
    path = seed_dir(out, variant, seed) / "eval" / f"{spec.name}.json"
    if path.exists():
        log(f"[eval] {variant.name} seed {seed} {spec.name}: done, skipped")
        return None
    episodes = min(spec.episodes, budget.episodes) if budget.episodes else spec.episodes
    channel = "" if spec.channel == "intact" else f", messages {spec.channel}"
    mask = "" if spec.mask == "sampled" else f", mask {spec.mask}"
    label = (
        f"[eval] {variant.name} seed {seed} {spec.name}: {episodes} episodes on "
        f"{spec.backend}{channel}{mask}"
    )
    return Job(
        label,
        _evaluate,
        (scenario, variant, seed, spec, policy_dir(scenario, out, variant, seed), episodes, path),
    )


def _evaluate(
    scenario, variant, seed, spec: EvalSpec, trained: Path, episodes: int, path: Path
) -> None:
    from learners.evaluation.evaluate import write_json
    from learners.networks.random_masks import KeepRates

    start = time.perf_counter()
    env_cfg = scenario.eval_env(variant, spec)
    rates = KeepRates()
    results = evaluate_trained(trained, env_cfg, episodes, spec, seed, keep_rates=rates)
    meta = {
        "variant": variant.name,
        "train_seed": seed,
        "backend": spec.backend,
        "episodes": episodes,
        "seed": spec.seed,
        "greedy": spec.greedy,
        "channel": spec.channel,
        "mask": spec.mask,
        # how the episodes were played, for replays (results/check_policy_files.py)
        "schedule": "full_batch" if spec.backend == "grid" and spec.batched else "envs",
        "kept": rates.summary(),
        "env": as_dict(env_cfg),
        "physics": dict(spec.physics),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    write_json(path, results, meta)


def baseline_job(scenario, spec: EvalSpec, baseline: str, out, budget, log) -> Job | None:
    """A baseline on the evaluation's episodes, stored as variant ``baseline-<name>``."""
    path = out / f"baseline-{baseline}" / "seed_0" / "eval" / f"{spec.name}.json"
    if path.exists():
        log(f"[eval] baseline {baseline} {spec.name}: done, skipped")
        return None
    episodes = min(spec.episodes, budget.episodes) if budget.episodes else spec.episodes
    label = f"[eval] baseline {baseline} {spec.name}: {episodes} episodes on {spec.backend}"
    return Job(label, _play_baseline, (scenario, spec, baseline, episodes, path))


def _play_baseline(scenario, spec: EvalSpec, baseline: str, episodes: int, path: Path) -> None:
    from learners.evaluation.evaluate import evaluate, write_json

    start = time.perf_counter()
    env_cfg = scenario.eval_env(scenario.variants[0], spec)
    env = mjnav.parallel_env(spec.backend, config=env_cfg, **spec.physics)
    try:
        agent = make_agent(env, baseline=baseline, seed=0)
        results = evaluate(env, agent, episodes, seed=spec.seed)
    finally:
        env.close()
    meta = {
        "variant": f"baseline-{baseline}",
        "train_seed": 0,
        "backend": spec.backend,
        "episodes": episodes,
        "seed": spec.seed,
        "greedy": spec.greedy,
        "env": as_dict(env_cfg),
        "physics": dict(spec.physics),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    write_json(path, results, meta)


def evaluate_trained(
    run_dir: Path, env_cfg, episodes: int, spec: EvalSpec, seed: int, progress=None, keep_rates=None
):
    """The estimates of the trained policy in ``run_dir`` on ``episodes`` of ``spec``'s
    episodes in ``env_cfg``, as every evaluation of a scenario (and ``mjnav eval``) plays
    them: on the grid all at once (``learners.evaluation.batch``, unless ``spec.batched``
    is false), else one by one in the env (``progress`` wraps their iterator); ``seed``,
    the training seed, seeds the policy's samples and, with a ``random`` mask, the
    mask's draws. ``keep_rates`` (``learners.networks.random_masks.KeepRates``) counts
    what the abstractor's masks keep on the grid."""
    if spec.backend == "grid" and spec.batched:
        return _evaluate_batched(run_dir, env_cfg, episodes, spec, seed, keep_rates)
    if spec.mask != "sampled":
        raise UserError(f"mask={spec.mask!r} needs the grid backend, played batched")
    return _evaluate_envs(run_dir, env_cfg, episodes, spec, seed, progress)


def _evaluate_batched(
    run_dir: Path, env_cfg, episodes: int, spec: EvalSpec, seed: int, keep_rates=None
):
    import torch

    from learners.evaluation.batch import evaluate_batch
    from mjnav.experiments.training import check_env_matches, load_trained

    trained, models = load_trained(run_dir)
    check_env_matches(trained.env, env_cfg)
    rng = np.random.default_rng([seed, spec.seed])  # the shuffle's permutations
    return evaluate_batch(
        models,
        env_cfg,
        episodes,
        seed=spec.seed,
        greedy=spec.greedy,
        generator=torch.Generator().manual_seed(seed),
        channel=spec.channel,
        rng=rng,
        mask=spec.mask,
        mask_generator=torch.Generator().manual_seed(mask_seed(seed, spec.seed)),
        keep_rates=keep_rates,
    )


def mask_seed(seed: int, episode_seed: int) -> int:
    """The seed of a ``random`` mask's draws, apart from the policy's own samples."""
    return int(np.random.SeedSequence([seed, episode_seed, 1]).generate_state(1)[0])


def _evaluate_envs(run_dir: Path, env_cfg, episodes: int, spec: EvalSpec, seed: int, progress=None):
    from learners.evaluation.evaluate import evaluate
    from learners.evaluation.transfer import TransferObserver

    env = mjnav.parallel_env(spec.backend, config=env_cfg, **spec.physics)
    try:
        agent = make_agent(env, run_dir=run_dir, greedy=spec.greedy, seed=seed)
        observer = TransferObserver if spec.backend == "mujoco" else None
        return evaluate(env, agent, episodes, seed=spec.seed, observer=observer, progress=progress)
    finally:
        env.close()


def video_phase(scenario: Scenario, out: Path, seed: int, log) -> None:
    from mjnav.media.video import record_rollout

    spec = scenario.video
    assert spec is not None
    variant = scenario.variant(spec.variant) if spec.variant else scenario.variants[0]
    path = out / "videos" / f"{variant.name}_seed{seed}_{spec.backend}.mp4"
    if path.exists():
        log(f"[video] {path.name}: done, skipped")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    env_cfg = mjnav.NavConfig.from_dict(scenario.variant_config(variant)["env"])
    env = mjnav.parallel_env(spec.backend, config=env_cfg, **spec.physics)
    try:
        agent = make_agent(env, run_dir=policy_dir(scenario, out, variant, seed), seed=seed)
        # Under another name until it is whole: an interrupted film is made again.
        partial = path.with_name(f"{path.stem}.partial{path.suffix}")
        frames = record_rollout(env, partial, spec.max_steps or None, seed=spec.seed, policy=agent)
        partial.replace(path)
    finally:
        env.close()
    log(f"[video] wrote {path} ({frames} frames)")


def report_phase(scenario: Scenario, out: Path) -> Path:
    """The report of ``out``, from the ``scenario.json`` that ``run`` wrote there."""
    from mjnav.experiments.reports.report import write_run_report

    return write_run_report(out, title=scenario.name)


def command_history(out: Path, command: str) -> list[str]:
    """Every distinct command that has run in ``out``, in the order of first use, with
    ``command`` last if it is new. A figure made over several runs (a resume, a
    re-evaluation) keeps the command that started it."""
    path = out / "scenario.json"
    old: Any = None
    if path.exists():
        with contextlib.suppress(ValueError, OSError):  # unreadable: no history
            old = json.loads(path.read_text())
    before: list[str] = []
    if isinstance(old, dict):
        listed = old.get("commands")
        if isinstance(listed, list):
            before = [c for c in listed if isinstance(c, str)]
        elif isinstance(old.get("command"), str):  # written before the history existed
            before = [old["command"]]
    before = [c for c in before if c]
    return before if command in before or not command else [*before, command]


def _write_meta(
    scenario: Scenario, out: Path, command: str, budget: Budget, seeds: Sequence[int]
) -> None:
    meta: dict[str, Any] = {
        **asdict(scenario.header),
        "scenario_file": str(scenario.path),
        "command": command,
        "commands": command_history(out, command),
        "curves": list(scenario.report.curves),
        "bars": list(scenario.report.bars),
        "variants": [v.name for v in scenario.variants],
        "evals": [e.name for e in scenario.evals],
        "claims": [asdict(c) for c in scenario.claims],
        "seeds_planned": list(seeds),
        "policies": {
            v.name: reused_from(scenario, v) for v in scenario.variants if reused_from(scenario, v)
        },
        "total_steps": {
            v.name: budget.total_steps or scenario.variant_config(v)["train"].get("total_steps")
            for v in scenario.variants
        },
    }
    (out / "scenario.json").write_text(json.dumps(meta, indent=2) + "\n")
