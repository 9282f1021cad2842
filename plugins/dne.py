"""Algorithm plugin ``dne``: deep neuroevolution, a genetic algorithm over network weights.

After Such et al. (2017), "Deep Neuroevolution: Genetic Algorithms Are a
Competitive Alternative for Training Deep Neural Networks for Reinforcement
Learning", as the thesis uses it (SPEC task 1, 3.3.1 and 3.3.5):

- an individual is the flattened parameter vector θ of :class:`plugins.nets.CameraNet`;
  generation 0 is ``population_size`` independently initialised networks, by
  default as the thesis's framework (Chainer) initialises its layers: weights
  ~ N(0, 1/fan_in), biases 0 (``init=lecun``; ``init=torch``: PyTorch's
  defaults, U(±1/√fan_in) weights and biases, which leave a random network all
  but blind to its input: on collective_transport its action scores move over
  observations by 17 % of its fixed offsets between actions, 51 % with lecun,
  and 9 of 24 such genomes never change action, 4 with lecun; docs/notes/2026-12-learning-signal.md,
  "collective_transport: the cause, and the fix");
- its fitness is the episode's reward summed over all robots (the mean over
  ``episodes_per_individual`` episodes); every robot of an individual runs that
  individual's network, in one batched forward pass per env step, greedy
  (argmax of the action scores) unless ``sample_actions``;
- the next generation is the elite — the best individual, copied unchanged —
  and ``population_size − 1`` children, each a uniformly chosen one of the
  ``parents`` best individuals plus σ·ε, ε ~ N(0, I); no crossover;
- the elite is evaluated again in each generation like everyone else, on that
  generation's episodes (as Such et al. do), so a lucky episode does not keep
  a weak individual on top;
- ``elite_candidates`` = C > 0: Such et al.'s choice of the elite. The C fittest
  of a generation and the elite carried into it each play ``elite_episodes`` more
  episodes (reset seeds ``SeedSequence([seed, 2, g])``-derived, the same for all
  candidates), and the best mean is the elite: it is carried over and ranks first
  among the parents (Such et al.'s ``P ← [Elite, P − {Elite}]``). The thesis says
  only that "the best individual" is kept. On collective_transport one genome's
  fitness spreads over start layouts more widely than a generation's genomes
  typically do on one layout (one elite: −2155 to +3534 over 5 layouts; the
  median range within a generation: 3279), so with C = 0 the
  elite that one layout picks is mostly luck, and a good genome is soon displaced
  (docs/notes/2026-12-collective-transport.md, "DNE's elites on fixed layouts"). Default 0: the earlier runs'
  behaviour. The extra episodes count as agent-steps.

Budget: ``ctx.total_steps`` agent-steps (each episode adds its robots' steps,
episode length × robots when no robot leaves early), checked between
generations, so the last generation may overrun it; also ``max_generations``
and ``patience``. A generation of the thesis's setting (24 individuals, 2000
steps, 36 robots) is 1.73 M agent-steps: pass ``--steps`` accordingly.

Episodes: individual ``i`` of generation ``g`` plays episode ``k`` with reset
seed ``SeedSequence([seed, g, 0 if common_episodes else i + 1, k])``; with
``common_episodes`` (default) all individuals of a generation meet the same
start layouts, so their fitnesses differ by their weights, not by luck. Each
child's parent and 32-bit mutation seed come from one ``numpy`` Generator seeded
with the run seed (its state is checkpointed, so an interrupted run resumes on the
same stream); its noise ε from ``numpy.random.default_rng(mutation seed)``.

Genomes as seed chains (Such et al.'s encoding): a genome is its initial weights'
seed followed by the mutation seeds of its lineage, so a checkpoint (and an archive)
holds ``population_size`` lists of 4-byte seeds and the fitnesses, not the weights:
24 genomes after 100 generations take about 10 KB, where the thesis's CameraNet
weights take megabytes. Loading rebuilds the weights (one draw of the network's size
per seed), bit for bit the trained ones (:func:`genome_from_chain`).

Arithmetic: ``precision=float32`` (default) or ``bfloat16``: the forward passes in
torch's CPU autocast arithmetic, camera images channels-last (oneDNN's layout for bfloat16
convolutions); each individual's weights are rounded to bfloat16 once for its episodes
(:func:`bfloat16_copy`, autocast's scores to the bit) instead of on every call. On a CPU
with AVX-512 BF16 or AMX that halves the forward pass of the thesis's CameraNet (36 robots,
32×32×12 images: 8.8 → 4.5 ms a step here under autocast, a quarter to a third less again with the
weights rounded once), two thirds of an episode step; a thesis-size generation on 2 cores
took 291 s in float32 and 223 s in bfloat16 (``benchmarks/perf/dne_generation.py``,
docs/notes/2026-12-speed.md; about 6 % less since). On a CPU without them bfloat16 is emulated and far
slower (an AVX2 AMD EPYC: 27.1 ms a step against float32's 7.8 ms at 16×16 images,
``benchmarks/perf/dne_generation.py --profile``), and
the run logs a warning (:func:`native_bfloat16`). The scores are float32's
rounded (about 3 significant digits), so a genome's greedy actions, and so its fitness,
can differ from float32's; selection and the elite's acting both use the run's precision.

Not batched over genomes: one forward pass per individual and step (all its robots in
one batch). Stacking all genomes' networks into one call (``torch.func.vmap`` over
``functional_call``) was measured slower here: 8 CameraNets on 36 robots 156 ms a step
against 76 ms one after another (the convolutions are compute-bound, the batching rule
adds copies); for 8 of key_to_door's MLPs it saved 12 % of a forward pass that is a
third of that task's step (``dne_generation.py --stacked 8``).

Individuals are evaluated by ``workers`` processes (``spawn``), each with its
own env from the runner's ``make_env`` (it must pickle; if it does not, the
run logs why and evaluates in this process). ``workers=1`` evaluates here.
Results do not depend on the number of workers.

``executor=ray`` evaluates each individual as a Ray task (one CPU each, no
retries) instead: on the Ray instance this process already uses (DNE running
inside a ``harness sweep --ray`` task uses the sweep's cluster), else on the
cluster at ``ray_address``, else at ``$RAY_ADDRESS``, else on a new local
instance of ``workers`` CPUs (0: all cores) that the run shuts down at its end.
Each Ray worker process builds the env once per run and reuses it; a blocked
``ray.wait`` gives its CPU back, so a DNE inside a Ray task does not starve its
own evaluations (checked on a 2-CPU instance, tests/test_ray.py). On a cluster,
every node needs harness, its plugins and whatever ``make_env`` imports. The
fitnesses and the elite are those of ``executor=processes`` for the same seed.
Without Ray installed, the run is refused before it starts (``pip install
'harness-marl[ray]'``).

Checkpoints (every generation, to ``<run_dir>/checkpoints/latest``): one
``population.npz`` (the last evaluated population, its fitnesses and the state
as JSON: generation, steps, mutation RNG, best fitness, stall count) written
atomically, and a readable copy of the state in ``state.json``. A generation is the
update boundary: a stop mid-generation drops it, and the checkpoint is the last whole
one, from which a resumed run evaluates the same generations as an uninterrupted one,
bit for bit (its episode seeds derive from the run seed and the generation). Where a
checkpoint is due (``run.checkpoint_every``) the one before is kept as the previous,
which the runner falls back to when the latest does not load.

Every individual (``<run_dir>/individuals.jsonl``, one line per generation): its fitness
and its episode summary (the task's metrics, e.g. collective_transport's food–nest
distance), in population order, index 0 the elite carried over (in generation 1,
individual 0); so what selection rewarded can be read afterwards, e.g. the correlation
of fitness with the distance in each generation (``benchmarks/investigations/dne_selection.py``). A resumed
run drops lines of generations its checkpoint does not have.
"""

from __future__ import annotations

import copy
import json
import math
import multiprocessing
import os
import pickle
import signal
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from harness.api import Algorithm, RunContext, Task, shared_policy_refusal
from harness.config import Pattern, option
from harness.hookspecs import hookimpl
from plugins.nets import CameraNet, batch_observations, camera_refusal


@dataclass
class Config:
    population_size: int = option(24, "Individuals per generation, the elite included (thesis: N = 24).",
                                  domain="at_least_one")
    parents: int = option(2, "Best individuals that children are bred from (thesis: T = 2).",
                          domain="at_least_one")
    sigma: float = option(0.02, "Mutation strength: child = parent + sigma * N(0, I) (thesis: 0.02).",
                          domain="positive")
    episodes_per_individual: int = option(1, "Episodes per fitness evaluation; fitness is their mean.",
                                          domain="at_least_one")
    common_episodes: bool = option(True, "All individuals of a generation play the same episode seeds.")
    max_generations: int = option(1000, "Stop after this many generations.", domain="at_least_one")
    patience: int = option(0, "Stop when the best fitness has not improved for this many generations (0: never).",
                           domain="non_negative")
    workers: int = option(0, "Evaluation processes (0: one per CPU core; 1: in the training process).",
                          domain="non_negative")
    sample_actions: bool = option(False, "Sample actions from softmax(scores) instead of taking the argmax.")
    hidden_units: int = option(256, "Units of each of the 2 fully connected layers (thesis: not given).",
                               domain="at_least_one")
    conv_channels: int = option(64, "Channels of each of the 4 conv layers (thesis: 64).",
                                domain="at_least_one")
    progress: bool = option(True, "Show a bar over each generation's individuals (on a terminal only).")
    executor: str = option("processes", "Where the population is evaluated: processes (dne.workers local "
                           "processes) or ray (one Ray task per individual; needs pip install 'harness-marl[ray]').",
                           choices=("processes", "ray"))
    ray_address: str = option("", "Ray cluster for executor=ray when this process has none yet "
                              "('': $RAY_ADDRESS, else a new local instance).",
                              domain=Pattern(r"|auto|(ray://)?[A-Za-z0-9_.-]+:[0-9]+",
                                             "'' (none), auto, HOST:PORT or ray://HOST:PORT"))
    precision: str = option("float32", "Arithmetic of the networks' forward passes: float32, or bfloat16 "
                            "(torch autocast, camera images channels-last: the forward pass about 2x faster on "
                            "CPUs with AVX-512 BF16 or AMX, about 3.5x slower on one without, such as an AVX2 CPU; "
                            "fitnesses are those of the bfloat16 network).",
                            choices=("float32", "bfloat16"))
    elite_candidates: int = option(0, "Such et al.'s elite: the elite carried over is the best of this many of a "
                                   "generation's fittest, and the previous elite, by the mean fitness over "
                                   "dne.elite_episodes more episodes (Such et al.: 10); 0: the generation's fittest "
                                   "on its own evaluation.", domain="non_negative")
    elite_episodes: int = option(5, "Episodes each elite candidate plays when elite_candidates > 0, the same "
                                 "start layouts for all of a generation's candidates (Such et al.: 30).",
                                 domain="at_least_one")
    init: str = option("lecun", "Initial weights of generation 0: lecun (weights ~ N(0, 1/fan_in), biases 0: "
                       "Chainer's defaults, the thesis's framework) or torch (PyTorch's defaults).",
                       choices=("lecun", "torch"))


# -- playing episodes (in this process or in a worker) ---------------------------------

def build_net(env: Task, config: Config) -> CameraNet:
    agent = env.possible_agents[0]
    for other in env.possible_agents[1:]:
        if env.observation_space(other) != env.observation_space(agent) or \
                env.action_space(other) != env.action_space(agent):
            raise ValueError(f"dne runs one network for all robots, but {other!r} has other spaces than {agent!r}")
    return CameraNet(env.observation_space(agent), int(env.action_space(agent).n),
                     hidden_units=config.hidden_units, conv_channels=config.conv_channels)


def action_scores(net: CameraNet, x, precision: str = "float32") -> torch.Tensor:
    """``net(x)`` in ``precision`` (:attr:`Config.precision`), as float32 scores.

    bfloat16 takes either the float32 network (run under torch's CPU autocast) or its
    :func:`bfloat16_copy` (run as it is: the same scores to the bit, without casting every
    weight on every call).
    """
    if precision == "float32":
        return net(x)
    # bfloat16: images channels-last, the layout oneDNN's bfloat16 convolutions
    # want (measured on this project's CameraNet: 4.9 -> 3.5 ms for 36 robots at 32x32).
    if isinstance(x, dict):
        x = {k: v.contiguous(memory_format=torch.channels_last) if v.dim() == 4 else v for k, v in x.items()}
    elif x.dim() == 4:
        x = x.contiguous(memory_format=torch.channels_last)
    if net.encoder.compute_dtype == torch.bfloat16:
        return net(x).float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        return net(x).float()


def native_bfloat16() -> bool:
    """Whether oneDNN runs bfloat16 natively on this CPU (AVX-512 BF16 or AMX). Without it
    bfloat16 is emulated: on an AVX2 AMD EPYC the thesis's CameraNet (36 robots, 16x16x12
    images) took 27.1 ms a step against float32's 7.8 ms (``benchmarks/perf/dne_generation.py
    --profile``)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def bfloat16_copy(net: CameraNet) -> CameraNet:
    """A copy of ``net`` with its weights rounded to bfloat16, for :func:`action_scores` with
    ``precision=bfloat16``.

    Autocast rounds every weight on every forward pass (344 k of them in collective_transport's
    network, 36 robots a step); a DNE individual's weights are fixed for its episodes, so they
    are rounded once. Rounding is the same (to nearest even), inputs are cast where autocast
    casts them (images after scaling, the other parts before the concatenation that feeds the
    first linear layer, which autocast would cast), so the scores are autocast's to the bit
    (tests/test_dne.py).
    """
    low = copy.deepcopy(net).to(torch.bfloat16)
    low.encoder.compute_dtype = torch.bfloat16
    return low


@torch.no_grad()
def play(env: Task, net: CameraNet, params: np.ndarray, seeds: list[int], sample_actions: bool,
         precision: str = "float32") -> dict:
    """Fitness (mean over the episodes of the reward summed over robots), mean summary, agent-steps."""
    vector_to_parameters(torch.from_numpy(params), net.parameters())
    if precision == "bfloat16":
        net = bfloat16_copy(net)
    agent = env.possible_agents[0]
    space = env.observation_space(agent)
    returns, summaries, agent_steps = [], [], 0
    for seed in seeds:
        observations, _ = env.reset(seed=seed)
        generator = torch.Generator().manual_seed(seed)
        total = 0.0
        while env.agents:
            agents = [a for a in env.agents if a in observations]
            scores = action_scores(net, batch_observations(observations, agents, space), precision)
            if sample_actions:
                actions = torch.multinomial(torch.softmax(scores, dim=1), 1, generator=generator)[:, 0]
            else:
                actions = scores.argmax(dim=1)
            observations, rewards, *_ = env.step(dict(zip(agents, actions.tolist())))
            total += float(sum(rewards.values()))
            agent_steps += len(agents)
        returns.append(total)
        summaries.append(env.episode_summary())
    summary = {k: float(np.mean([s[k] for s in summaries])) for k in summaries[0]
               if isinstance(summaries[0][k], (int, float, np.number, np.bool_))}
    return {"fitness": float(np.mean(returns)), "summary": summary, "agent_steps": agent_steps}


_WORKER: dict[str, Any] = {}


def _worker_init(make_env: Callable[[int], Task], seed: int, config: Config) -> None:
    # Ctrl-C reaches the whole process group; only the runner decides when to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    torch.set_num_threads(1)  # one core per worker
    env = make_env(seed)
    _WORKER.update(env=env, net=build_net(env, config), sample=config.sample_actions,
                   precision=config.precision)


def _worker_play(task: tuple[np.ndarray, list[int]]) -> dict:
    params, seeds = task
    return play(_WORKER["env"], _WORKER["net"], params, seeds, _WORKER["sample"], _WORKER["precision"])


_RAY_ENVS: dict[str, tuple[Task, CameraNet]] = {}
"""In a Ray worker process: run token -> (env, net), built on the run's first task there."""


def _ray_play(token: str, make_env: Callable[[int], Task], seed: int, config: Config,
              params: np.ndarray, seeds: list[int]) -> dict:
    """One individual's episodes, as a Ray task."""
    if token not in _RAY_ENVS:
        torch.set_num_threads(1)
        for old_env, _ in _RAY_ENVS.values():  # a finished run's env: let it go
            old_env.close()
        _RAY_ENVS.clear()
        env = make_env(seed)
        _RAY_ENVS[token] = (env, build_net(env, config))
    env, net = _RAY_ENVS[token]
    return play(env, net, params, seeds, config.sample_actions, config.precision)


RAY_MISSING = ("dne.executor=ray needs Ray, which is not installed: pip install 'harness-marl[ray]' "
               "(or pip install 'ray>=2.9'), or use dne.executor=processes")


class RayEvaluator:
    """The population's evaluations as Ray tasks (see the module docstring)."""

    def __init__(self, make_env, seed: int, config: Config, cpus: int):
        import uuid

        import ray

        self.ray, self.owns = ray, False
        if not ray.is_initialized():
            address = config.ray_address or os.environ.get("RAY_ADDRESS") or None
            env = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
            kwargs: dict[str, Any] = dict(address=address, include_dashboard=False,
                                          log_to_driver=False)
            if address is None:  # a local instance: its workers import what this process does
                env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
                kwargs["num_cpus"] = cpus
            ray.init(runtime_env={"env_vars": env}, **kwargs)
            self.owns = True
        self.remote = ray.remote(num_cpus=1, max_retries=0)(_ray_play)
        self.token = uuid.uuid4().hex
        self.make_env = ray.put(make_env)
        self.seed, self.config = seed, config

    def submit(self, tasks: list[tuple[np.ndarray, list[int]]]) -> list:
        return [self.remote.remote(self.token, self.make_env, self.seed, self.config, p, s)
                for p, s in tasks]

    def results(self, refs: list, should_stop: Callable[[], bool]):
        """Yields each result in order, or stops early (the rest cancelled) when asked."""
        pending = list(refs)
        for ref in refs:
            while True:
                ready, _ = self.ray.wait([ref], timeout=0.5)
                if ready:
                    break
                if should_stop():
                    self.cancel(pending)
                    return
            pending.remove(ref)
            yield self.ray.get(ref)

    def cancel(self, refs: list) -> None:
        for ref in refs:
            self.ray.cancel(ref, force=False)

    def close(self) -> None:
        if self.owns:
            self.ray.shutdown()


# -- the genetic algorithm ------------------------------------------------------------

def next_generation(population: np.ndarray, fitness: np.ndarray, rng: np.random.Generator,
                    parents: int, sigma: float, elite: int | None = None
                    ) -> tuple[np.ndarray, list[tuple[int, int | None]]]:
    """The elite unchanged at index 0, then children of the ``parents`` best: parent + sigma·ε,
    and each child's lineage: ``(index of its parent in population, mutation seed)`` (the
    elite's seed None). Such et al.'s encoding: ε is drawn from its own generator seeded with
    a 32-bit seed that ``rng`` draws (:func:`mutate`), so a genome is its list of seeds.

    ``elite``: the index of the individual to carry over (Such et al.'s re-evaluated elite),
    which then ranks first, ahead of the fittest, as Such et al.'s ``P ← [Elite, P − {Elite}]``:
    it is one of the parents; None: the fittest."""
    order = np.argsort(-fitness, kind="stable")  # ties: the lower index (the old elite) wins
    if elite is not None:
        order = np.concatenate([[elite], order[order != elite]])
    best = [int(i) for i in order[:parents]]
    children = np.empty_like(population)
    children[0] = population[best[0]]
    lineage: list[tuple[int, int | None]] = [(best[0], None)]
    for i in range(1, len(population)):
        parent = best[int(rng.integers(parents))]
        seed = int(rng.integers(MUTATION_SEEDS))
        children[i] = mutate(population[parent], seed, sigma)
        lineage.append((parent, seed))
    return children, lineage


MUTATION_SEEDS = 2 ** 32
"""Mutation seeds are drawn from [0, 2^32): a genome's chain stores them as uint32."""


def mutate(parent: np.ndarray, seed: int, sigma: float) -> np.ndarray:
    """``parent + sigma·ε``, ε ~ N(0, 1) in float32 from ``numpy.random.default_rng(seed)``:
    the one place a mutation is computed, so a genome rebuilt from its seeds
    (:func:`genome_from_chain`) equals the trained one bit for bit."""
    return parent + sigma * np.random.default_rng(seed).standard_normal(parent.shape, dtype=np.float32)


def genome_from_chain(env: Task, config: Config, chain: list[int]) -> np.ndarray:
    """The flat parameters of the genome whose seed chain is ``chain``: its initial weights'
    seed (:func:`initial_weights`), then one mutation seed per generation that mutated it."""
    params = _initial_from_seed(env, config, int(chain[0]))
    for seed in chain[1:]:
        params = mutate(params, int(seed), config.sigma)
    return params


INIT, EPISODE, ELITE = 0, 1, 2
"""Purposes of derived seeds: initial weights, episode resets, the elite candidates' episodes."""


INDIVIDUALS = "individuals.jsonl"


def _append_individuals(run_dir: str, generation: int, results: list[dict], chosen: dict | None = None) -> None:
    """One line per generation in ``run_dir/individuals.jsonl``: every individual's fitness
    and episode summary, in population order (index 0 is the elite kept from the last
    generation), so selection can be read afterwards (what the fitter individuals did);
    with ``elite_candidates``, under ``elite``: the candidates' indices, their mean fitness
    and summary over their extra episodes, and the index chosen."""
    line = {"generation": generation, "fitness": [float(r["fitness"]) for r in results],
            "summary": {k: [float(r["summary"][k]) for r in results] for k in results[0]["summary"]}}
    if chosen is not None:
        line["elite"] = chosen
    os.makedirs(run_dir, exist_ok=True)
    with open(os.path.join(run_dir, INDIVIDUALS), "a", encoding="utf-8") as f:
        f.write(json.dumps(line) + "\n")


def _trim_individuals(run_dir: str, generation: int) -> None:
    """Drop lines of generations after ``generation`` (the checkpoint's): written by a run
    stopped before it saved that generation, which the resumed run evaluates again."""
    path = os.path.join(run_dir, INDIVIDUALS)
    if not os.path.exists(path):
        return
    with open(path, encoding="utf-8") as f:
        lines = f.readlines()
    keep = []
    for raw in lines:
        try:
            if json.loads(raw)["generation"] <= generation:
                keep.append(raw if raw.endswith("\n") else raw + "\n")
        except (ValueError, KeyError, TypeError):
            continue      # a line cut short by a kill mid-write
    if keep != lines:
        tmp = path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as f:
            f.writelines(keep)
        os.replace(tmp, path)


def derived_seed(seed: int, purpose: int, *keys: int) -> int:
    """A well-mixed 32-bit seed from the run seed and integer keys."""
    return int(np.random.SeedSequence([seed & 0xFFFFFFFF, purpose, *keys]).generate_state(1)[0])


def initial_weights(env: Task, config: Config, seed: int, individual: int) -> np.ndarray:
    """The flat parameter vector of individual ``individual`` of generation 0 (``config.init``)."""
    return _initial_from_seed(env, config, derived_seed(seed, INIT, individual))


def _initial_from_seed(env: Task, config: Config, torch_seed: int) -> np.ndarray:
    """Initial weights (``config.init``) drawn by torch seeded with ``torch_seed``: a chain's
    first seed (:func:`genome_from_chain`)."""
    with torch.random.fork_rng():  # leave the global torch RNG alone
        torch.manual_seed(torch_seed)
        net = build_net(env, config)
        if config.init == "lecun":
            for m in net.modules():
                if isinstance(m, (torch.nn.Linear, torch.nn.Conv2d)):
                    torch.nn.init.normal_(m.weight, 0.0, 1.0 / math.sqrt(m.weight[0].numel()))
                    torch.nn.init.zeros_(m.bias)
        return parameters_to_vector(net.parameters()).detach().numpy().astype(np.float32)


def saved_population(path: str | os.PathLike, env: Task, config: Config
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """``(population, fitness, generation)`` of the checkpoint in ``path`` (a run's
    ``final/`` or ``checkpoints/latest/``), the weights rebuilt from their seed chains."""
    algo = DNEAlgorithm(config, lambda seed: env, seed=0)
    algo.load(str(path))
    if algo.chains is None:
        raise ValueError(f"dne checkpoint {str(path)!r} is from generation 0: no population yet")
    population = np.stack([genome_from_chain(env, config, c) for c in algo.chains])
    return population, algo.fitness, algo.generation


class DNEAlgorithm(Algorithm):
    name = "dne"
    description = "Deep neuroevolution (Such et al.): a genetic algorithm over the network's weights."
    Config = Config
    action_kinds = ("discrete",)
    competitive_ok = False

    @classmethod
    def supports(cls, task_cls, task_config=None, config=None):
        return (super().supports(task_cls, task_config, config)
                or shared_policy_refusal(cls.name, task_cls)
                or camera_refusal(cls.name, task_cls, task_config))

    @classmethod
    def check_run(cls, resolved) -> str | None:
        if resolved.algo_config.executor == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                return RAY_MISSING
        return None

    def __init__(self, config: Config, make_env, seed: int):
        super().__init__(config, make_env, seed)
        if config.parents < 1 or config.population_size < 2 or config.parents > config.population_size:
            raise ValueError(f"dne needs 1 <= parents <= population_size and population_size >= 2, "
                             f"got parents={config.parents}, population_size={config.population_size}")
        self.rng = np.random.default_rng(seed)
        """Mutation noise; its state is checkpointed with each generation."""
        self.population: np.ndarray | None = None
        """The last evaluated generation, (population_size, n_params) float32 (None after
        :meth:`load` until an env is at hand to rebuild it from ``chains``)."""
        self.chains: list[list[int]] | None = None
        """Each individual of ``population`` as Such et al.'s seed chain: its initial
        weights' seed, then its mutation seeds (:func:`genome_from_chain`); what a checkpoint
        holds instead of the weights."""
        self.fitness: np.ndarray | None = None
        self.elite_index: int | None = None
        """With ``elite_candidates``: the index in ``population`` of the re-evaluated elite."""
        self.generation = 0
        """Generations evaluated so far."""
        self.best_fitness = -math.inf
        self.stall = 0
        """Generations since the best fitness last improved."""
        self._env: Task | None = None
        self._net: CameraNet | None = None
        self._acting_ready = False
        """Whether ``_net`` holds the elite's weights (act); training overwrites them."""
        self._acting_net: CameraNet | None = None
        """What acts: ``_net``, or its bfloat16 copy (``precision=bfloat16``)."""

    # -- population ----------------------------------------------------------------

    def _network(self, env: Task) -> CameraNet:
        if self._net is None:
            self._net = build_net(env, self.config)
        return self._net

    def _initial_population(self, env: Task) -> np.ndarray:
        return np.stack([initial_weights(env, self.config, self.seed, i)
                         for i in range(self.config.population_size)])

    def _initial_chains(self) -> list[list[int]]:
        return [[derived_seed(self.seed, INIT, i)] for i in range(self.config.population_size)]

    def _rebuild(self, env: Task) -> None:
        """The population from its seed chains, after :meth:`load` (bit for bit the one saved)."""
        if self.population is None and self.chains is not None:
            self.population = np.stack([genome_from_chain(env, self.config, c) for c in self.chains])

    def _elite_index(self) -> int:
        if self.elite_index is not None:
            return int(self.elite_index)
        return int(np.argsort(-self.fitness, kind="stable")[0])

    def _seeds(self, generation: int, individual: int) -> list[int]:
        who = 0 if self.config.common_episodes else individual + 1
        return [derived_seed(self.seed, EPISODE, generation, who, k)
                for k in range(self.config.episodes_per_individual)]

    def _elite_seeds(self, generation: int) -> list[int]:
        return [derived_seed(self.seed, ELITE, generation, k) for k in range(self.config.elite_episodes)]

    def elite(self) -> np.ndarray:
        """Parameters of the best individual of the last evaluated generation (with
        ``elite_candidates``: the re-evaluated elite)."""
        if self.fitness is None:
            raise RuntimeError("dne: no generation has been evaluated yet")
        if self.population is None:  # loaded, not rebuilt yet: the elite alone
            return genome_from_chain(self._env or self.make_env(self.seed), self.config,
                                     self.chains[self._elite_index()])
        return self.population[self._elite_index()]

    # -- training ------------------------------------------------------------------

    def _why_done(self, ctx: RunContext) -> str | None:
        c = self.config
        if self.steps_done >= ctx.total_steps:
            return f"budget of {ctx.total_steps:,} agent-steps reached"
        if self.generation >= c.max_generations:
            return f"max_generations={c.max_generations} reached"
        if c.patience and self.stall >= c.patience:
            return f"best fitness {self.best_fitness:.4g} has not improved for {self.stall} generations"
        return None

    def _learn(self, ctx: RunContext) -> None:
        c = self.config
        if self._env is None:
            self._env = self.make_env(self.seed)
        n_params = parameters_to_vector(self._network(self._env).parameters()).numel()
        self._rebuild(self._env)
        if self.population is not None and self.population.shape[1] != n_params:
            raise ValueError(f"dne: the checkpoint's networks have {self.population.shape[1]} parameters, "
                             f"this config's {n_params} (hidden_units, conv_channels or the task changed?)")
        _trim_individuals(ctx.run_dir, self.generation)
        if c.precision == "bfloat16" and not native_bfloat16():
            ctx.log("dne: precision=bfloat16 on a CPU without native bfloat16 (no AVX-512 BF16 or AMX; "
                    "torch's CPU capability here: " + torch.backends.cpu.get_cpu_capability() + "): "
                    "the forward passes are emulated, about 3.5x slower than float32 on an AVX2 CPU; "
                    "--set dne.precision=float32 is the faster choice here")
        pool = self._start_workers(ctx)
        try:
            while not ctx.should_stop():
                why = self._why_done(ctx)
                if why is not None:
                    ctx.log(f"dne: stopping after generation {self.generation}: {why}")
                    break
                rng = np.random.Generator(type(self.rng.bit_generator)())
                rng.bit_generator.state = self.rng.bit_generator.state
                carried_over = self.population is not None
                if not carried_over:
                    candidates, chains = self._initial_population(self._env), self._initial_chains()
                else:
                    candidates, lineage = next_generation(self.population, self.fitness, rng,
                                                          c.parents, c.sigma, self.elite_index)
                    chains = [self.chains[parent] + ([] if seed is None else [seed])
                              for parent, seed in lineage]
                started = time.perf_counter()
                results = self._evaluate(candidates, pool, ctx)
                if results is None:  # stopped mid-generation: the checkpoint has the last whole one
                    break
                fitness = np.array([r["fitness"] for r in results])
                chosen = None
                if c.elite_candidates:
                    chosen = self._choose_elite(candidates, fitness, carried_over, pool, ctx)
                    if chosen is None:
                        break
                # Commit the generation only now, so save() always describes a finished one.
                self.rng = rng
                self.population = candidates
                self.chains = chains
                self.fitness = fitness
                self.elite_index = None if chosen is None else chosen["chosen"]
                self.generation += 1
                self.steps_done += sum(r["agent_steps"] for r in results)
                self.steps_done += 0 if chosen is None else chosen.pop("agent_steps")
                self._acting_ready = False
                self._record(ctx, results, seconds=time.perf_counter() - started, chosen=chosen)
        finally:
            if isinstance(pool, RayEvaluator):
                pool.close()
            elif pool is not None:
                pool.terminate()
                pool.join()
            self._env.close()
            self._env = None

    def worker_processes(self) -> int:
        if self.config.workers == 1 or self.config.executor == "ray":
            return 1
        return min(self.config.workers or len(os.sched_getaffinity(0)), self.config.population_size)

    def _start_workers(self, ctx: RunContext):
        workers = self.config.workers or len(os.sched_getaffinity(0))
        workers = min(workers, self.config.population_size)
        if workers <= 1 and self.config.executor != "ray":
            return None
        try:
            pickle.dumps(self.make_env)
        except Exception as exc:
            ctx.log(f"dne: make_env cannot be sent to worker processes ({type(exc).__name__}: {exc}); "
                    "evaluating in this process")
            return None
        if self.config.executor == "ray":
            evaluator = RayEvaluator(self.make_env, self.seed, self.config, cpus=max(1, workers))
            ctx.log(f"dne: evaluating on Ray ({'a new local instance' if evaluator.owns else 'the running instance'}"
                    f", {int(evaluator.ray.cluster_resources().get('CPU', 0))} CPUs)")
            return evaluator
        # spawn, not fork: a forked torch (or pymunk) process can deadlock.
        return multiprocessing.get_context("spawn").Pool(
            workers, initializer=_worker_init, initargs=(self.make_env, self.seed, self.config))

    def _choose_elite(self, candidates: np.ndarray, fitness: np.ndarray, carried_over: bool, pool,
                      ctx: RunContext) -> dict | None:
        """Such et al.'s elite: the ``elite_candidates`` fittest (and the previous elite, index 0,
        when this generation has one) each play ``elite_episodes`` more episodes, the same
        layouts for all; the best mean fitness is the elite (ties: the fitter by ``fitness``).
        None when stopped meanwhile."""
        order = [int(i) for i in np.argsort(-fitness, kind="stable")[:self.config.elite_candidates]]
        if carried_over and 0 not in order:
            order.append(0)
        seeds = self._elite_seeds(self.generation)
        tasks = [(candidates[i], [s]) for i in order for s in seeds]
        played = self._play_tasks(tasks, pool, ctx, f"dne elite candidates {self.generation}")
        if played is None:
            return None
        per = [played[j * len(seeds):(j + 1) * len(seeds)] for j in range(len(order))]
        means = [float(np.mean([r["fitness"] for r in rs])) for rs in per]
        keys = [k for k in per[0][0]["summary"]]
        return {"candidates": order, "fitness": means,
                "summary": {k: [float(np.mean([r["summary"][k] for r in rs])) for rs in per] for k in keys},
                "chosen": order[int(np.argmax(means))],
                "agent_steps": sum(r["agent_steps"] for r in played)}

    def _evaluate(self, candidates: np.ndarray, pool, ctx: RunContext) -> list[dict] | None:
        tasks = [(params, self._seeds(self.generation, i)) for i, params in enumerate(candidates)]
        return self._play_tasks(tasks, pool, ctx, f"dne generation {self.generation}")

    def _play_tasks(self, tasks: list[tuple[np.ndarray, list[int]]], pool, ctx: RunContext,
                    desc: str) -> list[dict] | None:
        """``play`` on every (parameters, seeds) task, in order; None when stopped meanwhile."""
        if pool is None:
            net = self._network(self._env)
            results_iter = (play(self._env, net, p, s, self.config.sample_actions, self.config.precision)
                            for p, s in tasks)
        elif isinstance(pool, RayEvaluator):
            refs = pool.submit(tasks)
            results_iter = pool.results(refs, ctx.should_stop)
        else:
            results_iter = pool.imap(_worker_play, tasks)
        bar = None
        if self.config.progress and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=len(tasks), desc=desc, unit="ind",
                       leave=False, dynamic_ncols=True)
        results = []
        try:
            for r in results_iter:
                results.append(r)
                if bar is not None:
                    fit = [x["fitness"] for x in results]
                    bar.set_postfix(best=f"{max(fit):.4g}", mean=f"{np.mean(fit):.4g}")
                    bar.update()
                if len(results) < len(tasks) and ctx.should_stop():
                    if isinstance(pool, RayEvaluator):
                        pool.cancel(refs[len(results):])
                    return None
        finally:
            if bar is not None:
                bar.close()
        if len(results) < len(tasks):  # Ray: stopped while waiting, the rest cancelled
            return None
        return results

    def _record(self, ctx: RunContext, results: list[dict], seconds: float, chosen: dict | None = None) -> None:
        best = float(self.fitness.max())
        if best > self.best_fitness:
            self.best_fitness, self.stall = best, 0
        else:
            self.stall += 1
        elite = results[int(np.argsort(-self.fitness, kind="stable")[0])]["summary"]
        population = {f"population_{name}_{k}": float(stat([r["summary"][k] for r in results]))
                      for name, stat in (("mean", np.mean), ("min", np.min), ("max", np.max)) for k in elite}
        reevaluated = {}
        if chosen is not None:  # the elite's mean over its extra episodes: a steadier curve
            j = chosen["candidates"].index(chosen["chosen"])
            reevaluated = {"elite_mean_fitness": chosen["fitness"][j],
                           **{f"elite_mean_{k}": v[j] for k, v in chosen["summary"].items()}}
        ctx.report(self.steps_done, {
            "generation": self.generation, "fitness_best": best, "fitness_mean": float(self.fitness.mean()),
            "fitness_std": float(self.fitness.std()), "fitness_best_ever": self.best_fitness,
            **elite, **population, **reevaluated})
        ctx.log(f"dne: generation {self.generation}: fitness best {best:.4g}, mean "
                f"{self.fitness.mean():.4g}; {self.steps_done:,} agent-steps; evaluated in {seconds:.1f} s")
        ctx.progress(self.steps_done)
        _append_individuals(ctx.run_dir, self.generation, results, chosen)
        # Every generation is a boundary and is saved; where one is due the runner keeps the
        # checkpoint before it as the previous one (checkpoint_due), to fall back to.
        ctx.checkpoint_due(self.steps_done)
        self.save(ctx.checkpoint_dir)

    # -- acting --------------------------------------------------------------------

    def act(self, env: Task, observations: dict[str, np.ndarray]) -> dict[str, Any]:
        return self.act_batch([env], [observations])[0]

    @torch.no_grad()
    def act_batch(self, envs, observations) -> list[dict[str, Any]]:
        """The elite's actions for the live agents of every copy, in one forward pass."""
        members = [(c, a) for c, (env, obs) in enumerate(zip(envs, observations))
                   for a in env.agents if a in obs]
        out: list[dict[str, Any]] = [{} for _ in envs]
        if not members:
            return out
        net = self._network(envs[0])
        if not self._acting_ready:
            if self.fitness is None:
                raise RuntimeError("dne: act() before learn() or load()")
            elite = (self.population[self._elite_index()] if self.population is not None else
                     genome_from_chain(envs[0], self.config, self.chains[self._elite_index()]))
            vector_to_parameters(torch.from_numpy(elite.copy()), net.parameters())
            self._acting_net = bfloat16_copy(net) if self.config.precision == "bfloat16" else net
            self._acting_ready = True
        net = self._acting_net
        # Keys "c/agent" keep the copies' agents apart in one stacked batch.
        flat = {f"{c}/{a}": observations[c][a] for c, a in members}
        scores = action_scores(net, batch_observations(flat, list(flat), envs[0].observation_space(members[0][1])),
                               self.config.precision)
        if self.config.sample_actions:
            actions = torch.multinomial(torch.softmax(scores, dim=1), 1)[:, 0]
        else:
            actions = scores.argmax(dim=1)
        for (c, a), u in zip(members, actions.tolist()):
            out[c][a] = u
        return out

    # -- checkpoints ---------------------------------------------------------------

    def _state(self) -> dict:
        return {"algorithm": self.name, "generation": self.generation, "steps_done": int(self.steps_done),
                "best_fitness": self.best_fitness if math.isfinite(self.best_fitness) else None,
                "stall": self.stall, "rng": self.rng.bit_generator.state, "elite_index": self.elite_index,
                "sigma": self.config.sigma, "genomes": "seed chains"}

    def save(self, path: str) -> None:
        os.makedirs(path, exist_ok=True)
        try:  # the runner's manifest of what is about to be replaced (a resumed run's latest)
            os.remove(os.path.join(path, "manifest.json"))
        except FileNotFoundError:
            pass
        state = self._state()
        arrays = {"state": np.array(json.dumps(state))}
        if self.fitness is not None:
            # Such et al.'s compact encoding: each genome as its seed chain, all chains
            # end to end with their lengths (a population's weights are rebuilt on load).
            arrays.update(chains=np.array([s for c in self.chains for s in c], dtype=np.uint32),
                          chain_lengths=np.array([len(c) for c in self.chains], dtype=np.int64),
                          fitness=self.fitness)
        tmp = os.path.join(path, "population.tmp.npz")
        with open(tmp, "wb") as f:  # one file, replaced at once: a crash keeps the old generation
            np.savez(f, **arrays)
        os.replace(tmp, os.path.join(path, "population.npz"))
        with open(os.path.join(path, "state.json"), "w") as f:
            json.dump({**state, "fitness": None if self.fitness is None else self.fitness.tolist()}, f, indent=1)

    def load(self, path: str) -> None:
        """Read and check a generation's checkpoint: every array is read whole (the archive's
        CRCs catch a flipped or missing byte) and must fit the others, so a damaged one
        raises here and the runner falls back to the previous checkpoint."""
        with np.load(os.path.join(path, "population.npz")) as data:
            state = json.loads(str(data["state"]))
            flat = data["chains"] if "chains" in data else None
            lengths = data["chain_lengths"] if "chain_lengths" in data else None
            fitness = data["fitness"] if "fitness" in data else None
            if "population" in data:
                raise ValueError(f"dne checkpoint {path!r} holds its population as weights: it "
                                 "was saved before genomes were seed chains (before 2026-12-22), whose "
                                 "mutations this version cannot continue; start the run again")
        generation, elite = int(state["generation"]), state.get("elite_index")
        if (flat is None) != (fitness is None) or (flat is None) != (generation == 0) \
                or (flat is None) != (lengths is None):
            raise ValueError(f"dne checkpoint {path!r}: generation {generation} with "
                             f"{'no' if flat is None else ''} seed chains and "
                             f"{'no' if fitness is None else ''} fitnesses")
        chains = None
        if flat is not None:
            if (fitness.ndim != 1 or lengths.shape != fitness.shape or flat.dtype != np.uint32
                    or int(lengths.sum()) != len(flat) or lengths.min() < 1
                    or lengths.max() > generation):
                raise ValueError(f"dne checkpoint {path!r}: {len(fitness)} fitnesses, chain lengths "
                                 f"{lengths.tolist()} and {len(flat)} seeds do not fit generation "
                                 f"{generation}")
            if float(state.get("sigma", self.config.sigma)) != self.config.sigma:
                raise ValueError(f"dne checkpoint {path!r}: its genomes were mutated with sigma "
                                 f"{state['sigma']}, this config has {self.config.sigma}")
            ends = np.cumsum(lengths)
            chains = [flat[e - n:e].tolist() for e, n in zip(ends, lengths)]
            if elite is not None and not 0 <= int(elite) < len(chains):
                raise ValueError(f"dne checkpoint {path!r}: elite index {elite} of {len(chains)}")
        rng = np.random.default_rng()
        rng.bit_generator.state = state["rng"]
        self.population, self.chains, self.fitness = None, chains, fitness
        self.generation = generation
        self.steps_done = int(state["steps_done"])
        self.best_fitness = -math.inf if state["best_fitness"] is None else float(state["best_fitness"])
        self.stall = int(state["stall"])
        self.elite_index = elite  # absent in checkpoints from before elite_candidates
        self.rng = rng
        self._acting_ready = False


@hookimpl
def harness_register(registry) -> None:
    registry.add_algorithm(DNEAlgorithm)
