"""A pipeline says where it is: "stage 1 of 2: warmup (...)", and on Ctrl-C in a stage one
resume command, the pipeline's."""

from __future__ import annotations

import re
from dataclasses import dataclass

import toy_task
from harness import plugins
from harness import run as runner
from harness.config import option
from harness.hookspecs import hookimpl


@dataclass
class PlannedConfig(toy_task.ToyLearnerConfig):
    stage_steps: int = option(40, "Agent-steps of the warm-up stage.")
    stage_interrupt_at: int = option(-1, "interrupt_at of the warm-up stage.")


class PlannedPipeline(toy_task.ToyLearner):
    """A warm-up stage run, declared in planned_stages, then its own training."""

    name = "toy_planned"
    Config = PlannedConfig

    def planned_stages(self):
        return [("warmup", "toy_learner", self.config.stage_steps)]

    def _learn(self, ctx):
        stage = ctx.run_stage("warmup", algo="toy_learner", steps=self.config.stage_steps,
                              sections={"toy_learner": {
                                  "interrupt_at": self.config.stage_interrupt_at}})
        if stage.status == "finished":
            super()._learn(ctx)


class PlannedPlugin:
    @staticmethod
    @hookimpl
    def harness_register(registry):
        registry.add_algorithm(PlannedPipeline)


def _run(results, *sets):
    pm, registry = plugins.build(builtin=(), entry_points=False,
                                 extra=[("toy", toy_task), ("planned", PlannedPlugin)])
    spec = runner.RunSpec.from_sources(task="toy_walk", algo="toy_planned", steps=60,
                                       sets=["run.eval_episodes=1", "run.progress=false", *sets])
    return runner.run(spec, results=results, pm=pm, registry=registry)


def test_a_pipeline_names_its_stage_among_all_of_them(results):
    result = _run(results)
    assert result.status == "finished"
    log = (result.run_dir / "log.txt").read_text()
    assert ("stage 1 of 2: warmup (toy_learner, 40 agent-steps); then this run's own training "
            "(toy_planned, 60): 60 agent-steps after this stage") in log


def test_an_interrupted_stage_gives_one_resume_command_the_pipelines(results, capsys):
    result = _run(results, "toy_planned.stage_interrupt_at=10")
    assert result.status == "interrupted"
    err = capsys.readouterr().err
    assert err.count("resume with: harness run --resume") == 1
    assert f"resume with: harness run --resume {result.run_id}" in err
    assert f"resuming run {result.run_id} resumes it" in err


def test_a_pipeline_counts_all_its_stages_on_one_bar_with_an_eta(results, capsys, monkeypatch):
    from harness.run import progress

    monkeypatch.setattr(progress, "STATUS_EVERY_S", 0.0)  # every update prints a status line
    result = _run(results, "run.progress=true")
    assert result.status == "finished"
    lines = [line for line in capsys.readouterr().err.splitlines()
             if "toy_planned pipeline, all stages:" in line]
    # 40 agent-steps of the warm-up stage then 60 of its own: one count to 100 over both
    assert lines and all("/100 agent-steps" in line for line in lines)
    during_stage = [line for line in lines if "(stage 1 of 2: warmup)" in line]
    own = [line for line in lines if "(own training)" in line]
    assert during_stage and own
    assert any("left" in line for line in during_stage)  # an ETA over everything still to do
    def count(line):
        return int(re.search(r"all stages: (\d+)/100", line).group(1))

    counts = [count(line) for line in lines]
    assert counts == sorted(counts) and max(counts) <= 100
    assert max(count(line) for line in during_stage) <= 40
    assert min(count(line) for line in own) > 40
