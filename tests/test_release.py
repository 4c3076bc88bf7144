"""Released models: the run the validation split selects, and its name in the benchmark."""

import dataclasses
import json

import pytest

from agents.baselines import label
from agents.policy_file import PolicyFile
from agents.release import run_name, runs_of, select


def _run(folder, name, tier, algorithm, seed, successes, mean_score, **training):
    run = folder / name
    run.mkdir()
    validation = {"successes": successes, "episodes": 14, "mean_score": mean_score}
    spec = PolicyFile(tier=tier, algorithm=algorithm, observations=("h", "theta"), history_length=1, resting=False,
                      layers=2, training={"seed": seed, "validation": validation, **training})  # fmt: skip
    (run / "policy.json").write_text(json.dumps(dataclasses.asdict(spec)))
    return run


def test_selection_prefers_successes_then_the_mean_score_and_names_runs_as_the_benchmark_does(tmp_path):
    _run(tmp_path, "realistic-ppo-0", "realistic", "ppo", 0, 14, 0.57)
    _run(tmp_path, "realistic-ppo-1", "realistic", "ppo", 1, 13, 0.70)  # higher mean, one failure more
    best = _run(tmp_path, "realistic-residual_ppo-0", "realistic", "residual_ppo", 0, 14, 0.62)
    _run(tmp_path, "hard-ppo-0", "hard", "ppo", 0, 14, 0.99)  # another tier's: never chosen here
    (tmp_path / "realistic-unfinished-0").mkdir()  # no policy file: not a run
    assert len(runs_of(tmp_path, "realistic")) == 3
    assert select(tmp_path, "realistic") == best
    # build_controllers adds the seed only where an algorithm has several policies for the tier
    assert run_name(best) == "residual_ppo"
    assert run_name(tmp_path / "realistic-ppo-1") == "ppo@1"
    assert run_name(tmp_path / "hard-ppo-0") == "ppo"


def test_a_run_with_domain_randomisation_is_named_apart_from_its_algorithms_nominal_runs(tmp_path):
    _run(tmp_path, "realistic-ppo-0", "realistic", "ppo", 0, 14, 0.57)
    _run(tmp_path, "realistic-ppo-1", "realistic", "ppo", 1, 14, 0.55)
    randomised = _run(tmp_path, "realistic-ppo_dr-0", "realistic", "ppo", 0, 14, 0.5, randomise_hardware=True)
    assert run_name(randomised) == "ppo_dr"
    assert run_name(tmp_path / "realistic-ppo-0") == "ppo@0"  # the seeds of the nominal runs only
    assert label("ppo_dr") == "PPO, randomised hardware"
    assert label("residual_ppo_dr@2") == "residual PPO, randomised hardware, seed 2"
    both = _run(tmp_path, "realistic-ppo_full_dr-0", "realistic", "ppo", 0, 14, 0.5, randomise_hardware=True,
                randomise_plate=True)  # fmt: skip
    plate = _run(tmp_path, "realistic-ppo_plate_dr-0", "realistic", "ppo", 0, 14, 0.5, randomise_plate=True)
    assert (run_name(both), run_name(plate)) == ("ppo_full_dr", "ppo_plate_dr")
    assert label("residual_ppo_full_dr") == "residual PPO, randomised plate and hardware"
    assert label("ppo_plate_dr@1") == "PPO, randomised plate, seed 1"


def test_a_tier_without_runs_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="disturbed"):
        select(tmp_path, "disturbed")


def test_the_model_card_gives_the_stability_envelope_beside_the_lqgs_and_marks_heights_training_never_flies():
    from types import SimpleNamespace

    from agents.benchmark import EnvelopeResult
    from agents.release import envelope_line

    def searched(controller, *rows):
        return [EnvelopeResult("hard", controller, h, flutter, recovery) for h, flutter, recovery in rows]

    policy = searched("ppo@0", (None, 3.55, 2.9), (1.0, 3.13, None), (0.5, None, 2.77))
    lqg = searched("gain_scheduled_lqg", (None, None, 3.62), (1.0, 3.73, 3.6), (0.5, 3.73, 3.58))
    other = [dataclasses.replace(e, tier="realistic", flutter_speed=1.0) for e in policy]  # another tier's
    result = SimpleNamespace(envelope=other + policy + lqg, reference="gain_scheduled_lqg")
    (line,) = envelope_line(result, "hard", "ppo@0")
    assert ("free air 3.55 / 2.90 (the gain-scheduled LQG > 4 / 3.62); "
            "H = 1 (outside the training envelope) 3.13 / < 1.5 (the gain-scheduled LQG 3.73 / 3.60); "
            "H = 0.5 > 4 / 2.77 (the gain-scheduled LQG 3.73 / 3.58).") in line  # fmt: skip
    # the realistic tier trains up to H = 1: inside its envelope there
    assert "outside" not in envelope_line(result, "realistic", "ppo@0")[0]
    assert envelope_line(result, "hard", "sac@0") == []  # not searched: no line
